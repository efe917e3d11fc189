"""``shoal plan`` end to end at 10^3, 10^4, 10^5 vehicles (issue #13 step 7: < 3 s at 10^5).

    python bench/plan.py [--limit K] [--exact-up-to N]

Random positions (seeded, uniform in a square of side 1.5 * 3.5 * sqrt(N) m) written as the
JSON ``shoal plan`` reads; each N is timed as a subprocess (``python -m shoal.launch.cli
plan FILE``: imports, parsing, the plan, the crossing count, the JSON output) and, in this
process, stage by stage (``doc``: the printed document, its own crossing count included).  ``crossings`` is the printed count (``exact`` false: it stopped
at ``--crossings-limit``); with ``--exact-up-to`` N the exact count (limit 0) is also timed
for sizes up to N.  Wall-clock figures on a shared machine: read them as an order of
magnitude, take the best of ``--repeat``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from shoal.assign import plan
from shoal.geometry import count_crossings
from shoal.launch import plan as plan_cmd
from shoal.pattern import make_pattern


def positions(n: int, kind: str = "random", seed: int = 1) -> np.ndarray:
    """``random``: uniform in a square (dense crossings: the first pass finds the limit);
    ``near``: the pattern's own slots plus 0.5 m noise (TOLC still sends many vehicles far:
    sparser crossings, long legs - the grid decides)."""
    rng = np.random.default_rng(seed)
    if kind == "near":
        return make_pattern("pyramid", 3.5, 30.0).slots(n).xy + rng.normal(0, 0.5, (n, 2))
    side = 1.5 * 3.5 * np.sqrt(n)
    return rng.uniform(-side / 2, side / 2, (n, 2))


def write(path: Path, p: np.ndarray) -> None:
    path.write_text(json.dumps([{"id": i + 1, "x": float(x), "y": float(y)}
                                for i, (x, y) in enumerate(p)]))


def end_to_end(path: Path, limit: int) -> tuple[float, dict]:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "shoal.launch.cli", "plan", str(path),
                        "--crossings-limit", str(limit)], capture_output=True, text=True,
                       check=True)
    return time.perf_counter() - t0, json.loads(r.stdout)


def stages(path: Path, limit: int) -> dict:
    t = {}
    t0 = time.perf_counter()
    ids, pts = plan_cmd.read_positions(str(path))
    t["read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = plan(ids, pts, make_pattern("pyramid", 3.5, 30.0), "tolc", crossings=False)
    t["plan"] = time.perf_counter() - t0
    goals = res.slots[[res.ord_of[v] for v in res.ids]]
    t0 = time.perf_counter()
    count_crossings(pts, goals, limit=limit or None)
    t["count"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    plan_cmd.encode(plan_cmd.plan_json(res, pts, "pyramid", 3.5, 30.0, limit))
    t["document"] = time.perf_counter() - t0  # plan_json + encode (it counts again)
    return t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=plan_cmd.CROSSINGS_LIMIT)
    ap.add_argument("--exact-up-to", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--kinds", default="random,near", help="spawn kinds (random, near)")
    a = ap.parse_args(argv)
    print(f"{'kind':<7} {'N':>7} {'end-to-end s':>12} {'read':>6} {'plan':>6} {'count':>6} {'doc':>6} "
          f"{'crossings':>10} {'exact':>5}  {'exact count (limit 0)':>22}")
    with tempfile.TemporaryDirectory() as tmp:
        for kind, n in ((k, n) for k in a.kinds.split(",") for n in (1_000, 10_000, 100_000)):
            path = Path(tmp) / f"pos-{kind}-{n}.json"
            write(path, positions(n, kind))
            best, out = min((end_to_end(path, a.limit) for _ in range(a.repeat)),
                            key=lambda x: x[0])
            st = stages(path, a.limit)
            exact = ""
            if n <= a.exact_up_to:
                t0 = time.perf_counter()
                _, full = end_to_end(path, 0)
                exact = f"{full['crossings']} in {time.perf_counter() - t0:.2f} s"
            print(f"{kind:<7} {n:>7} {best:>12.2f} {st['read']:>6.2f} {st['plan']:>6.2f} "
                  f"{st['count']:>6.2f} {st['document']:>6.2f} {out['crossings']:>10} "
                  f"{str(out['crossings_exact']).lower():>5}  {exact:>22}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
