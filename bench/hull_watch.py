"""Clean runs (no faults), in-process: the motion's hull watch on vs off.

    nice -n 10 /work/venv/bin/python bench/hull_watch.py [--seeds 20] [names...]

"watch" is the code as it is (a hull seen in the corridor stops a move, a member is given
way; docs/vehicle.md "Hulls in the corridor"); "no-watch" replaces ``scan.frame_points`` in
the motion and detour modules by the frames' obstacle points alone, i.e. the transit watch
of before (planning is the same in both: without a fault every hull seen is a member).
Scenarios: the fault tests' five-vehicle swarm (``faults-5``) and shipped ones.  Columns:
runs, complete, median and max t_cvg (s), runs with a hard hull contact (> 0.3 m/s), median
of the largest relative distance error, wall seconds.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import shoal.vehicle.detour as detour
import shoal.vehicle.motion as motion
from shoal import scenario as sc
from shoal.launch.experiments import faults as fault_runs
from shoal.launch.inputs import scenarios

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "faults"))
from conftest import SMALL  # noqa: E402

NAMES = ("faults-5", "open-water-10", "reef-10", "paper-blender-6")
WATCH = motion.frame_points


def no_watch(frame, me, radius, skip=()):
    return np.asarray(frame.obstacles, dtype=float).reshape(-1, 2)


def make(name: str, seed: int) -> sc.Scenario:
    if name == "faults-5":
        return sc.loads(SMALL.format(seed=seed))
    return scenarios.load(name, seed=seed)[0]


def row(name: str, mode: str, seeds: range, tmp: Path) -> str:
    motion.frame_points = detour.frame_points = WATCH if mode == "watch" else no_watch
    t0, rs = time.monotonic(), []
    for seed in seeds:
        r = fault_runs.run_inproc(make(name, seed), Path(tempfile.mkdtemp(dir=tmp)))
        rs.append(r)
    ok = [r for r in rs if r["converged"]]
    t = [r["t_cvg_s"] for r in ok if r["t_cvg_s"] is not None]
    contact = sum(bool(r["safety"]["contact_violations"]) for r in rs)
    err = np.median([r["metrics"]["max_rel_distance_error"] for r in ok]) if ok else np.nan
    cells = [name, mode, len(rs), len(ok), f"{np.median(t):.1f}" if t else "-",
             f"{max(t):.1f}" if t else "-", contact, f"{err:.3f}",
             f"{time.monotonic() - t0:.0f}"]
    return "| " + " | ".join(str(c) for c in cells) + " |"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", default=list(NAMES))
    p.add_argument("--seeds", type=int, default=20)
    a = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-hull-watch-"))
    print("| scenario | mode | runs | complete | median t_cvg s | max t_cvg s "
          "| hard contact | median max rel dist err | wall s |")
    print("|" + "---|" * 9)
    for name in a.names:
        for mode in ("watch", "no-watch"):
            print(row(name, mode, range(1, a.seeds + 1), tmp), flush=True)
    print(f"\n(runs kept in {tmp})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
