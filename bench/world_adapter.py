"""Pacing of ``shoal world`` behind a real router: target vs achieved real-time factor.

Starts ``shoal router`` (no auth) and ``shoal world --autostart`` for N idle vehicles
(no agents: what the adapter + World cost when nobody talks), runs ``--sim-s`` simulated
seconds and reads ``world.json``.  A target the loop cannot reach shows the flat-out rate.

    /work/venv/bin/python bench/world_adapter.py [--n 10 50] [--rtf 20 200 100000] [--sim-s 60]
"""

import argparse
import json
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

from shoal.world import router

SCENARIO = """
name = "bench-world-adapter"
seed = 1
[swarm]
count = {n}
spawn = {{ area = [[-{half}, -{half}], [{half}, {half}]], min_separation = 2.0 }}
[run]
rtf = {rtf}
max_sim_s = {sim_s}
"""


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def one(n: int, rtf: float, sim_s: float, ep: str, tmp: Path) -> dict:
    scn = tmp / f"s{n}-{rtf}.toml"
    # a dense enough square that every vehicle sees a neighbour (spawn's Assumption 1)
    scn.write_text(SCENARIO.format(n=n, half=1.2 * n ** 0.5 + 2, rtf=rtf, sim_s=sim_s))
    out = tmp / f"o{n}-{rtf}"
    cmd = [sys.executable, "-m", "shoal.launch.cli", "world", "--scenario", str(scn),
           "--run", "bench", "--connect", ep, "--out", str(out), "--autostart"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=sim_s / min(rtf, 5) + 120)
    if r.returncode != 0:
        raise RuntimeError(f"world exited {r.returncode}: {r.stderr[-800:]}")
    rep = json.loads((out / "world.json").read_text())
    return {"n": n, "target": rtf, "achieved": rep["rtf_achieved"], "wall_s": rep["wall_s"],
            "steps": rep["steps"], "published": rep["bus"]["published"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[10, 50])
    ap.add_argument("--rtf", type=float, nargs="+", default=[20.0, 200.0, 100000.0])
    ap.add_argument("--sim-s", type=float, default=60.0)
    args = ap.parse_args()
    ep = free_endpoint()
    proc = router.spawn(ep)
    try:
        with tempfile.TemporaryDirectory() as d:
            print(f"{'N':>4} {'target rtf':>11} {'achieved':>9} {'wall s':>7} {'steps':>6} "
                  f"{'msgs out':>9}")
            for n in args.n:
                for rtf in args.rtf:
                    r = one(n, rtf, args.sim_s, ep, Path(d))
                    print(f"{r['n']:>4} {r['target']:>11g} {r['achieved']:>9.1f} "
                          f"{r['wall_s']:>7.2f} {r['steps']:>6} {r['published']:>9}")
    finally:
        proc.terminate()
        proc.wait(timeout=10)


if __name__ == "__main__":
    main()
