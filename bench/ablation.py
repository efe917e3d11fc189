"""Paper vs improved, one deviation at a time (docs/performance.md "deviations").

    python bench/ablation.py [names ...] [--seeds 1 2 3 4] [--controller hybrid]

Runs ``shoal run --inproc`` (one process, virtual clock: deterministic, fast) for
* ``improved``: the scenario defaults;
* ``paper``: every vehicle option back to the paper's reading (beta paper, ADWCC loops
  from the obstacle, 24-frame scans, damped steps, the bounded stop, no settle, all
  neighbours kept, stop-and-shoot scans);
* ``-X``: the defaults with only option X back to the paper's value;
and prints, per scenario and configuration, over the seeds: runs converged, mean t_cvg,
mean t_cvg / t_lb, and the worst distance / angle errors (Table-1 metrics).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np

PAPER = {"beta": "paper", "hampered": "adwcc", "loop_scan": "full", "step": "adwcc",
         "stop_rule": "bounded", "settle": "none", "outliers": "keep", "scan_motion": "stop"}
NAMES = ["paper-blender-6", "paper-matlab-10", "open-water-10", "reef-10"]


def _runs():
    spec = importlib.util.spec_from_file_location("bench_runs", Path(__file__).with_name("runs.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def configs() -> dict[str, dict[str, str]]:
    out = {"improved": {}, "paper": dict(PAPER)}
    for k, v in PAPER.items():
        out[f"-{k}"] = {k: v}
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", default=NAMES)
    p.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3, 4])
    p.add_argument("--controller", default="hybrid")
    p.add_argument("--only", default="", help="comma-separated configurations to run, e.g. "
                   "--only=improved,-settle (default: all)")
    p.add_argument("--out", default="runs/ablation")
    a = p.parse_args()
    runs = _runs()
    head = f"{'scenario':>16} {'config':>12} {'conv':>5} {'t_cvg':>7} {'ratio':>6} " \
           f"{'max d':>6} {'max phi':>7}"
    print(head)
    for name in a.names:
        for cfg, over in configs().items():
            if a.only and cfg not in a.only.split(","):
                continue
            extra = [x for k, v in over.items() for x in ("--set", f"strategy.{k}={v}")]
            res = [runs.one(name, a.controller, sd, None,
                            Path(a.out) / f"{name}-{cfg}-{sd}", extra, inproc=True)
                   for sd in a.seeds]
            conv = sum(bool(s.get("converged")) for s in res)
            t = [s["t_cvg_s"] for s in res if s.get("t_cvg_s") is not None]
            r = [s["t_cvg_over_t_lb"] for s in res if s.get("t_cvg_over_t_lb") is not None]
            m = [s.get("metrics", {}) for s in res]
            d = max((abs(x.get("max_rel_distance_error") or 0) for x in m), default=0)
            f = max((abs(x.get("max_rel_angle_error") or 0) for x in m), default=0)
            print(f"{name:>16} {cfg:>12} {conv:>2}/{len(res):<2} "
                  f"{(np.mean(t) if t else float('nan')):>7.1f} "
                  f"{(np.mean(r) if r else float('nan')):>6.2f} {d:>6.1%} {f:>7.1%}",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
