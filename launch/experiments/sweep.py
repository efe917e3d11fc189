"""``shoal sweep SCENARIO``: a grid of runs, resumable, with ``results.csv`` and figures.

    shoal sweep paper-matlab-10 --count 6,10,21,55 --seeds 20 --controller hybrid,consensus \
        --assign tolc,tolc-uncross,hungarian --out DIR [--jobs J] [--inproc]

Every grid point (N, seed, controller, assignment) is one ``shoal run`` subprocess (multi-
process, or ``--inproc``), ``--jobs`` of them at a time, in ``DIR/runs/<run id>/`` (run id
``n<N>-<controller>-<assignment>-s<seed>``) with its stdout / stderr in ``sweep.out`` /
``sweep.err`` and the sweep's verdict in ``outcome.json``.  ``--count`` rescales the
scenario to N vehicles at constant density (:mod:`shoal.launch.experiments.scaling`); ``--obstacles K``
replaces its rocks by K random ones per seed (the paper's Fig. 7 protocol).

* **Resumable**: a run whose ``summary.json`` is complete (parses, has the contract keys,
  did not end interrupted) is skipped, and so is one recorded as failed in its
  ``outcome.json`` unless ``--retry-failed``.  A second invocation of a finished sweep
  starts nothing.
* **A failed run is a row, not the end**: status ``failed`` (exit 1, a crash, ``--timeout``)
  or ``bad_input`` (exit 2, e.g. no spawn satisfies Assumption 1 at this N) with the last
  line of its stderr as ``error``; the sweep goes on.  Status ``converged`` (exit 0) and
  ``not_converged`` (exit 3) are complete runs.
* **Outputs**: ``DIR/sweep.json`` (the grid), ``DIR/results.csv`` (:mod:`.results`,
  rewritten after every run), ``DIR/plots/*.png`` (:mod:`.plots`; ``shoal report DIR``
  re-renders them).  A progress line with ETA is drawn on a terminal.

Exit codes: 0 every run complete; 1 some runs failed (all were attempted); 2 bad input (the
scenario, an override, the grid); 130 interrupted (running children stopped, finished rows
kept).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from shoal import exitcodes
from shoal import scenario as sc
from shoal.launch.analysis import results
from shoal.launch.experiments.grid import (
    Point,
    build_grid,
    complete_summary,
    last_line,
    read_outcome,
    status_of,
)


def add_arguments(p) -> None:
    p.add_argument("scenario", metavar="SCENARIO", help="a scenario file or a shipped name")
    p.add_argument("--out", required=True, metavar="DIR", help="sweep directory")
    p.add_argument("--count", default=None, metavar="N1,N2,...",
                   help="swarm sizes (rescaled random spawn at constant density)")
    p.add_argument("--seeds", default="1", metavar="K | A-B | S1,S2",
                   help="K seeds 1..K, a range A-B, or a list (default 1)")
    p.add_argument("--controller", default=None, metavar="C1,C2",
                   help=f"controllers ({', '.join(sc.CONTROLLERS)} or plugins, docs/plugins.md; "
                   "default: the scenario's)")
    p.add_argument("--assign", default=None, metavar="A1,A2",
                   help=f"assignments ({', '.join(sc.ASSIGNMENTS)} or plugins; default: the scenario's)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scenario key in every run (repeatable)")
    p.add_argument("--obstacles", type=int, default=None, metavar="K",
                   help="replace the obstacles by K random rocks per seed (paper Fig. 7)")
    p.add_argument("--jobs", type=int, default=1, metavar="J", help="runs at a time (default 1)")
    p.add_argument("--inproc", action="store_true", help="in-process runs (shoal run --inproc)")
    p.add_argument("--no-record", action="store_true",
                   help="with --inproc: no run.mcap per run (saves disk on big sweeps)")
    p.add_argument("--timeout", type=float, default=0.0, metavar="S",
                   help="wall seconds per run before it is stopped and recorded failed "
                        "(default: none)")
    p.add_argument("--retry-failed", action="store_true", help="re-run runs recorded failed")
    p.add_argument("--dry-run", action="store_true", help="print the grid and exit")
    p.add_argument("--progress", choices=["auto", "always", "never"], default="auto")


class Sweep:
    def __init__(self, args, base: sc.Scenario, points: list[Point], out: Path):
        self.args, self.base, self.points, self.out = args, base, points, out
        self.rows: dict[str, dict] = {}
        self.stop: str | None = None
        self.running: dict[str, tuple[subprocess.Popen, Point, float]] = {}
        tty = {"auto": sys.stdout.isatty(), "always": True, "never": False}[args.progress]
        self.tty = tty
        self.started = self.done_now = 0
        self.t0 = time.monotonic()
        self._width = 0

    def run_dir(self, p: Point) -> Path:
        return self.out / "runs" / p.run_id

    def argv(self, p: Point) -> list[str]:
        d = self.run_dir(p)
        argv = [sys.executable, "-m", "shoal.launch.cli", "run", str(d / "input.json"),
                "--out", str(d), "--progress", "never"]
        if self.args.inproc:
            argv.append("--inproc")
            if self.args.no_record:
                argv.append("--no-record")
        return argv

    # -- the record
    def record(self, p: Point, summary: dict | None) -> None:
        self.rows[p.run_id] = results.row(p.params(self.base.name), summary)

    def write_results(self) -> None:
        order = [p.run_id for p in self.points if p.run_id in self.rows]
        results.write(self.out / "results.csv", [self.rows[k] for k in order])

    def resume(self) -> list[Point]:
        """Record what is already complete; return the points still to run."""
        todo = []
        for p in self.points:
            d = self.run_dir(p)
            s = complete_summary(d / "summary.json")
            o = read_outcome(d)
            if s is not None and (o is None or o.get("status") != "failed"):
                p.exit_code = o.get("exit_code") if o else (exitcodes.OK if s.get("converged")
                                                         else exitcodes.NOT_CONVERGED)
                p.status = status_of(p.exit_code, s)
                self.record(p, s)
            elif o is not None and o.get("status") in ("failed", "bad_input") \
                    and not self.args.retry_failed:
                p.status, p.exit_code, p.error = o["status"], o.get("exit_code"), o.get("error")
                self.record(p, s)
            else:
                todo.append(p)
        return todo

    def launch(self, p: Point) -> None:
        d = self.run_dir(p)
        d.mkdir(parents=True, exist_ok=True)
        (d / "outcome.json").unlink(missing_ok=True)
        (d / "input.json").write_text(json.dumps(sc.to_dict(p.scenario), indent=1) + "\n")
        with open(d / "sweep.out", "wb") as so, open(d / "sweep.err", "wb") as se:
            proc = subprocess.Popen(self.argv(p), stdout=so, stderr=se, stdin=subprocess.DEVNULL,
                                    start_new_session=True)
        self.running[p.run_id] = (proc, p, time.monotonic())
        self.started += 1

    def finish(self, p: Point, code: int | None, wall: float, timed_out: bool = False) -> None:
        d = self.run_dir(p)
        s = complete_summary(d / "summary.json")
        p.exit_code, p.wall_s = code, wall
        p.status = "failed" if timed_out else status_of(code, s)
        if p.status in ("failed", "bad_input"):
            p.error = (f"timed out after {self.args.timeout:g} s" if timed_out
                       else last_line(d / "sweep.err") or f"exit code {code}")
        (d / "outcome.json").write_text(json.dumps({
            "status": p.status, "exit_code": code, "error": p.error, "wall_s": wall}) + "\n")
        self.record(p, s)
        self.done_now += 1
        self.write_results()

    def _kill(self, proc: subprocess.Popen, grace: float) -> None:
        for sig, wait in ((signal.SIGTERM, grace), (signal.SIGKILL, 5.0)):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                return
            try:
                proc.wait(wait)
                return
            except subprocess.TimeoutExpired:
                continue

    def poll(self) -> None:
        now = time.monotonic()
        for run_id, (proc, p, t0) in list(self.running.items()):
            code = proc.poll()
            timed_out = code is None and self.args.timeout > 0 and now - t0 > self.args.timeout
            if timed_out:
                self._kill(proc, 15.0)
                code = proc.returncode
            if code is not None:
                del self.running[run_id]
                self.finish(p, code, time.monotonic() - t0, timed_out)

    def interrupt_all(self) -> None:
        for proc, _, _ in self.running.values():
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for proc, _, _ in list(self.running.values()):
            self._kill(proc, 20.0)
        self.running.clear()

    # -- progress
    def line(self, total: int) -> str:
        el = time.monotonic() - self.t0
        eta = "-"
        if self.done_now:
            left = total - self.done_now
            eta = _dur(el / self.done_now * left)
        counts = {}
        for r in self.rows.values():
            counts[r["status"]] = counts.get(r["status"], 0) + 1
        stat = " ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        return (f"[{self.done_now}/{total}] {_dur(el)} elapsed, ETA {eta}  {stat}  "
                f"running: {', '.join(sorted(self.running))[:60]}")

    def draw(self, total: int) -> None:
        if self.tty:
            text = self.line(total)
            sys.stdout.write("\r" + text + " " * max(0, self._width - len(text)))
            sys.stdout.flush()
            self._width = len(text)

    def go(self, todo: list[Point]) -> None:
        queue = list(todo)
        last = 0.0
        while (queue or self.running) and not self.stop:
            while queue and len(self.running) < max(1, self.args.jobs):
                p = queue.pop(0)
                if p.error:  # could not even be built: a bad_input row
                    p.status = "bad_input"
                    self.record(p, None)
                    continue
                self.launch(p)
            self.poll()
            now = time.monotonic()
            if now - last > 1.0:
                self.draw(len(todo))
                last = now
            time.sleep(0.05)
        if self.stop:
            self.interrupt_all()
        if self.tty:
            sys.stdout.write("\n")


def code_version() -> dict:
    """The git commit of the code the runs use, and the tracked files that differ from it
    (best effort: {} outside a git checkout).  Recorded at the start and the end of a sweep
    in sweep.json, so a sweep over a changing tree says so."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10).stdout.splitlines()
    except (OSError, subprocess.SubprocessError):
        return {}
    return {"head": head, "modified_files": sorted(x[3:] for x in dirty)} if head else {}


def _dur(s: float) -> str:
    s = int(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def main(args) -> int:
    from shoal.spawn import SpawnError

    try:
        base, points = build_grid(args)
    except (sc.ScenarioError, SpawnError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return exitcodes.INPUT
    out = Path(args.out)
    if args.dry_run:
        for p in points:
            done = complete_summary(out / "runs" / p.run_id / "summary.json") is not None
            print(f"{p.run_id}: {'complete' if done else 'to run'}")
        print(f"{len(points)} runs, jobs {args.jobs}, {'in-process' if args.inproc else 'processes'}")
        return exitcodes.OK
    out.mkdir(parents=True, exist_ok=True)
    meta = {"scenario": base.name, "source": args.scenario, "count": args.count,
            "seeds": args.seeds, "controller": args.controller, "assign": args.assign,
            "set": args.set, "inproc": args.inproc, "obstacles": args.obstacles,
            "code_at_start": code_version(), "runs": [p.run_id for p in points]}
    (out / "sweep.json").write_text(json.dumps(meta, indent=1) + "\n")
    sweep = Sweep(args, base, points, out)
    todo = sweep.resume()
    print(f"{base.name}: {len(points)} runs, {len(points) - len(todo)} already complete, "
          f"{len(todo)} to run ({args.jobs} at a time, "
          f"{'in-process' if args.inproc else 'multi-process'}) -> {out}", flush=True)

    def on_signal(signum, _frame):
        sweep.stop = signal.Signals(signum).name

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        sweep.go(todo)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        sweep.write_results()
        meta["code_at_end"] = code_version()
        (out / "sweep.json").write_text(json.dumps(meta, indent=1) + "\n")
    rows = [sweep.rows[p.run_id] for p in points if p.run_id in sweep.rows]
    try:
        from shoal.launch.analysis import plots

        made = plots.render(out)
        print(f"wrote {out / 'results.csv'} and {len(made)} figures in {out / 'plots'}")
    except Exception as e:  # figures are a convenience; the CSV is the record
        print(f"warning: no figures: {type(e).__name__}: {e}", file=sys.stderr)
    print(results.summarise(rows))
    if sweep.stop:
        print(f"interrupted ({sweep.stop}); finished runs kept, rerun to resume",
              file=sys.stderr)
        return exitcodes.INTERRUPTED
    failed = [r["run_id"] for r in rows if r["status"] in ("failed", "bad_input")]
    if failed:
        print(f"{len(failed)} run(s) failed: {', '.join(failed[:10])}"
              + (" ..." if len(failed) > 10 else ""), file=sys.stderr)
        return exitcodes.FAIL
    return exitcodes.OK
