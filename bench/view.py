"""Does the live view slow a run?  The same run with and without ``--view`` (docs/run.md).

    python bench/view.py                                  # swarm-55, rtf 20, 60 sim s, x2
    python bench/view.py paper-matlab-10 --rtf 40 --sim 120 --repeats 3
    python bench/view.py --inproc reef-10 --rtf 20        # in one process

Multi-process runs (router, world, one process per vehicle) alternate: without the view,
then with ``--view`` and a page connected (an aiohttp WebSocket client in this process that
reads every update, as the browser's page does, but draws nothing: the machine's two cores
are the run's).  Columns: achieved real-time factor, run wall seconds, launcher CPU
seconds (recorder, state and the view's thread), the record's message counts (all, and
Truth / Status / Tx / Rx), and for the view what the page received: updates, truth
frames, MB, and the Tx / Rx it was not sent (thinned to keep up).
``--inproc`` runs with ``--view`` are paced to ``--rtf`` (the view's pacing) and compared
with unpaced runs: only the record counts are comparable there (deterministic: equal).

Then the view's own cost, independent of the machine's load: every message of the last
plain run's run.mcap through ``Hub.tap`` (what the recorder thread pays) and ``Hub.flush``
(the server thread, one update per 0.1 s wall at ``--rtf``), in CPU microseconds per
message and as a share of one core at ``--rtf``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

KINDS = ("Truth", "Status", "Tx", "Rx", "Sense")


class Page(threading.Thread):
    """A WebSocket reader of the view (what a browser's page receives, not drawn)."""

    def __init__(self, url: str):
        super().__init__(daemon=True)
        self.url = url.replace("http://", "ws://").rstrip("/") + "/ws"
        self.updates = self.frames = self.bytes = 0
        self.decimated: dict = {}
        self.ended = threading.Event()

    def run(self) -> None:
        asyncio.run(self._read())

    async def _read(self) -> None:
        import aiohttp

        async with aiohttp.ClientSession() as http, \
                http.ws_connect(self.url, max_msg_size=1 << 28) as ws:
            async for msg in ws:
                self.bytes += len(msg.data)
                m = json.loads(msg.data)
                if m.get("type") == "update":
                    self.updates += 1
                    self.frames += len(m["frames"])
                    self.decimated = m.get("decimated", self.decimated)
                elif m.get("type") == "end":
                    self.ended.set()
                    return


def one(name: str, rtf: float, sim: float, out: Path, view: bool, inproc: bool) -> dict:
    argv = [sys.executable, "-m", "shoal.launch.cli", "run", name, "--out", str(out),
            "--progress", "never", "--rtf", str(rtf), "--set", f"run.max_sim_s={sim}"]
    argv += ["--inproc"] if inproc else []
    argv += ["--view", "--view-linger", "5"] if view else []
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    page = None
    for line in p.stdout:
        if view and page is None and line.startswith("view: "):
            page = Page(line.split()[1])
            page.start()
    p.wait()
    if page is not None:
        page.ended.wait(10)
    s = json.loads((out / "summary.json").read_text())
    row = {"view": view, "exit": p.returncode, "rtf": s.get("rtf_achieved") or 0.0,
           "wall": s.get("run", {}).get("wall_s") if isinstance(s.get("run"), dict) else None,
           "cpu": (s.get("cpu_s") or {}).get("launcher", 0.0),
           "messages": (s.get("recorder") or {}).get("messages", 0),
           **{k: s.get("messages", {}).get(k, 0) for k in KINDS}}
    if page is not None:
        row.update(updates=page.updates, frames=page.frames, mb=page.bytes / 1e6,
                   thinned_tx=page.decimated.get("tx", 0), thinned_rx=page.decimated.get("rx", 0))
    return row


def hub_cost(run_dir: Path, rtf: float) -> str:
    """CPU the hub spends on one recorded run, replayed as fast as it goes."""
    from shoal.launch.analysis import recorder
    from shoal.launch.inputs.scenarios import read_resolved
    from shoal.launch.view.hub import Hub

    s = read_resolved(run_dir / "scenario.json")
    msgs = [(k, m) for k, m, _, _ in recorder.read(run_dir / "run.mcap") if not isinstance(m, dict)]
    sim = max(getattr(m, "t", 0.0) for _, m in msgs)
    per_update = max(1, int(len(msgs) / (sim / (0.1 * rtf))))  # messages per 0.1 s wall
    hub = Hub(s)
    tap_s = flush_s = 0.0
    for i in range(0, len(msgs), per_update):
        t0 = time.process_time()
        for k, m in msgs[i:i + per_update]:
            hub.tap(k, m)
        t1 = time.process_time()
        hub.flush()
        tap_s, flush_s = tap_s + t1 - t0, flush_s + time.process_time() - t1
    wall = sim / rtf
    return (f"hub on {run_dir.name}: {len(msgs)} messages, {sim:.0f} sim s; tap "
            f"{1e6 * tap_s / len(msgs):.2f} us/message ({100 * tap_s / wall:.1f} % of a core at "
            f"rtf {rtf:g}), flush {1e3 * flush_s / max(1, len(msgs) // per_update):.2f} ms/update "
            f"({100 * flush_s / wall:.1f} % of a core)")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("name", nargs="?", default="swarm-55")
    p.add_argument("--rtf", type=float, default=20.0)
    p.add_argument("--sim", type=float, default=60.0, help="sim seconds per run")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--inproc", action="store_true")
    p.add_argument("--out", default="runs/bench-view")
    a = p.parse_args()
    print(f"{a.name}, {'in-process' if a.inproc else 'multi-process'}, rtf {a.rtf:g} asked, "
          f"{a.sim:g} sim s per run")
    head = (f"{'view':>5} {'exit':>4} {'rtf':>6} {'cpu s':>6} {'msgs':>8} "
            + " ".join(f"{k:>7}" for k in KINDS)
            + f" {'updates':>7} {'frames':>6} {'MB':>6} {'thin tx':>7} {'thin rx':>7}")
    print(head)
    t0 = time.monotonic()
    for rep in range(a.repeats):
        for view in (False, True):
            r = one(a.name, a.rtf, a.sim, Path(a.out) / f"{'view' if view else 'plain'}-{rep}",
                    view, a.inproc)
            tail = (f" {r['updates']:>7} {r['frames']:>6} {r['mb']:>6.1f} {r['thinned_tx']:>7} "
                    f"{r['thinned_rx']:>7}") if view else ""
            print(f"{'yes' if view else 'no':>5} {r['exit']:>4} {r['rtf']:>6.2f} {r['cpu']:>6.1f} "
                  f"{r['messages']:>8} " + " ".join(f"{r[k]:>7}" for k in KINDS) + tail,
                  flush=True)
    print(f"({time.monotonic() - t0:.0f} s)")
    print(hub_cost(Path(a.out) / f"plain-{a.repeats - 1}", a.rtf))
    return 0


if __name__ == "__main__":
    sys.exit(main())
