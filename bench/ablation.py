"""The two profiles and every deviation of "shoal", one switch at a time (docs/results.md).

    python bench/ablation.py [names ...] [--seeds 10] [--obstacles 4] [--jobs 2]
    python bench/ablation.py paper-matlab-10 --obstacles 4 --seeds 10 --out runs/ablation-fig7

Runs ``shoal sweep --inproc`` (one process per run, virtual clock: deterministic, fast) for
* ``shoal``: ``strategy.profile = "shoal"`` (the defaults);
* ``paper``: ``strategy.profile = "paper"`` (every switch at the paper's reading and the
  paper's movement noise, ``shoal.scenario.PROFILES``);
* ``-X``: profile shoal with only switch X at the paper's value (what X is worth to shoal);
* ``+X``: profile paper with only switch X at shoal's value (what X alone changes in the
  paper's reading);
and prints, per scenario and configuration, over the seeds: runs converged, mean t_cvg,
mean t_cvg / t_lb, the worst distance / angle errors (Table-1 metrics), the median of the
per-run maxima, runs over the paper's 25 % / 40 %, and children on the wrong side of their
parent's axis.  ``--obstacles K`` gives each seed K random rocks (Fig. 7's protocol, as
``shoal sweep --obstacles``).  A configuration whose sweep directory is complete is read,
not rerun.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from shoal.scenario import PROFILES

NAMES = ["paper-blender-6", "paper-matlab-10"]


def switches() -> dict[str, tuple[str, str]]:
    """Every switch the profiles set, as ``section.key`` -> (paper value, shoal value)."""
    out = {}
    for section, table in PROFILES["paper"].items():
        for key, value in table.items():
            mine = PROFILES["shoal"][section][key]
            if mine != value:
                out[f"{section}.{key}"] = (value, mine)
    return out


def configs() -> dict[str, list[str]]:
    out = {"shoal": ["strategy.profile=shoal"], "paper": ["strategy.profile=paper"]}
    for key, (paper, _) in switches().items():
        out[f"-{key.split('.')[1]}"] = ["strategy.profile=shoal", f"{key}={paper}"]
    for key, (_, shoal) in switches().items():
        out[f"+{key.split('.')[1]}"] = ["strategy.profile=paper", f"{key}={shoal}"]
    return out


def sweep(name: str, sets: list[str], a, out: Path) -> list[dict]:
    argv = [sys.executable, "-m", "shoal.launch.cli", "sweep", name, "--seeds", str(a.seeds),
            "--controller", a.controller, "--inproc", "--no-record", "--jobs", str(a.jobs),
            "--progress", "never", "--timeout", "600", "--out", str(out)]
    if a.obstacles:
        argv += ["--obstacles", str(a.obstacles)]
    for s in sets:
        argv += ["--set", s]
    subprocess.run(argv, capture_output=True, text=True)
    res = []
    for p in sorted((out / "runs").glob("*/summary.json")):
        try:
            res.append(json.loads(p.read_text()))
        except (OSError, ValueError):
            pass
    return res


def line(name: str, cfg: str, res: list[dict]) -> str:
    conv = sum(bool(s.get("converged")) for s in res)
    t = [s["t_cvg_s"] for s in res if s.get("t_cvg_s") is not None]
    r = [s["t_cvg_over_t_lb"] for s in res if s.get("t_cvg_over_t_lb") is not None]
    m = [s.get("metrics", {}) for s in res]
    d = np.array([abs(x.get("max_rel_distance_error") or 0) for x in m] or [np.nan])
    f = np.array([abs(x.get("max_rel_angle_error") or 0) for x in m] or [np.nan])
    wrong = sum(int(x.get("wrong_side_children") or 0) for x in m)
    return (f"{name:>16} {cfg:>16} {conv:>3}/{len(res):<3} "
            f"{(np.mean(t) if t else float('nan')):>7.1f} "
            f"{(np.mean(r) if r else float('nan')):>6.2f} {np.max(d):>7.1%} {np.max(f):>8.1%} "
            f"{np.median(d):>7.1%} {np.median(f):>8.1%} {int(np.sum(d > 0.25)):>5} "
            f"{int(np.sum(f > 0.40)):>5} {wrong:>5}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", default=NAMES)
    p.add_argument("--seeds", type=int, default=10, help="seeds 1..K")
    p.add_argument("--controller", default="hybrid")
    p.add_argument("--obstacles", type=int, default=0,
                   help="K random rocks per seed (Fig. 7's protocol; default: the scenario's)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--only", default="", help="comma-separated configurations to run, e.g. "
                   "--only=shoal,-settle (default: all)")
    p.add_argument("--out", default="runs/ablation")
    a = p.parse_args()
    print(f"{'scenario':>16} {'config':>16} {'conv':>7} {'t_cvg':>7} {'ratio':>6} "
          f"{'max d':>7} {'max phi':>8} {'med d':>7} {'med phi':>8} {'>25%':>5} {'>40%':>5} "
          f"{'wrong':>5}", flush=True)
    for name in a.names:
        for cfg, sets in configs().items():
            if a.only and cfg not in a.only.split(","):
                continue
            res = sweep(name, sets, a, Path(a.out) / f"{name}_{cfg}")
            print(line(name, cfg, res), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
