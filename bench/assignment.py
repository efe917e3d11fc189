"""Assignment benchmark: wall time, total / optimum, longest / bottleneck optimum, crossings.

    /work/venv/bin/python bench/assignment.py                     # the full table (~6 min)
    /work/venv/bin/python bench/assignment.py --sizes 10,100,1000 # a quick one

Starts: uniform random in a square of side ``d_e * sqrt(N)`` (one vehicle per d_e^2, about
the pyramid's own density), stream ``shoal.rng.stream(seed, "bench-assignment", N)``.
Time (wall, and CPU time of this process — the honest figure on a shared machine) =
``shoal.assign.plan(..., crossings=False)``: pose (eq. 5), slots and the assignment,
without the exact crossing count, which is timed separately (``count_s``).  ``total/opt`` is
the total over ``hungarian``'s (the minimum), ``long/bn`` the longest leg over
``bottleneck``'s (the minimum longest leg); both are blank where the exact methods are not
run (N above ``--exact-max``).  Three more tables: how the exact methods scale (where they
stop being feasible), and plain ``tolc``'s crossing pairs on the shipped 10- and 55-vehicle
random spawns (docs/design.md §5 measured about 1 and 13 before any code existed).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from shoal.assign import EXACT_MAX, METHODS, plan
from shoal.geometry import count_crossings
from shoal.pattern import make_pattern
from shoal.rng import stream

EXACT = ("hungarian", "capt", "bottleneck")


def starts(n: int, seed: int, d_e: float) -> np.ndarray:
    side = d_e * math.sqrt(n)
    return stream(seed, "bench-assignment", n).uniform(0.0, side, (n, 2))


def timed(repeat: int, fn, *args, **kw):
    """(best wall time, best CPU time of this process, result) over ``repeat`` calls."""
    best, cpu, out = math.inf, math.inf, None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn(*args, **kw)
        best = min(best, time.perf_counter() - t)
        cpu = min(cpu, time.process_time() - c)
    return best, cpu, out


def skipped(m: str, n: int, exact_max: int, uncross_max: int) -> str:
    if m in EXACT and n > exact_max:
        return "skipped: n x n cost matrix (see the exact table)"
    if m == "tolc-uncross" and n > uncross_max:
        return "skipped: tolc's crossings grow ~n^2 (see docs)"
    return ""


def run_size(n: int, seeds: int, pattern, d_e: float, exact_max: int, count_max: int,
             uncross_max: int):
    rows = {m: [] for m in METHODS}
    for seed in range(seeds):
        pts = starts(n, seed, d_e)
        ids = list(range(1, n + 1))
        plans = {}
        for m in METHODS:
            if skipped(m, n, exact_max, uncross_max):
                continue
            repeat = 5 if n <= 1000 else 1
            t, cpu, p = timed(repeat, plan, ids, pts, pattern, m, crossings=False)
            goals = np.array([p.slot_of(v) for v in ids])
            if n <= count_max or m != "tolc":
                tc, _, cross = timed(1, count_crossings, pts, goals)
            else:
                tc, cross = math.nan, -1
            plans[m] = p
            rows[m].append({"t": t, "cpu": cpu, "tc": tc, "cross": cross, "total": p.total,
                            "longest": p.longest})
        for m, p in plans.items():
            r = rows[m][-1]
            r["ratio"] = p.total / plans["hungarian"].total if "hungarian" in plans else math.nan
            r["lratio"] = (p.longest / plans["bottleneck"].longest
                           if "bottleneck" in plans else math.nan)
    return rows


def fmt(v, spec):
    return "" if isinstance(v, float) and math.isnan(v) else format(v, spec)


def main_table(sizes, pattern, d_e, exact_max, count_max, uncross_max):
    print(f"{'N':>7} {'method':<13} {'seeds':>5} {'time_s':>9} {'cpu_s':>9} {'total/opt':>9} "
          f"{'long/bn':>8} {'crossings':>10} {'count_s':>8}")
    for n in sizes:
        seeds = 5 if n <= 100 else 3 if n <= 1000 else 1
        rows = run_size(n, seeds, pattern, d_e, exact_max, count_max, uncross_max)
        for m in METHODS:
            if not rows[m]:
                print(f"{n:>7} {m:<13} {'':>5}   {skipped(m, n, exact_max, uncross_max)}")
                continue
            r = rows[m]

            def mean(key, r=r):
                return statistics.fmean(x[key] for x in r)

            cross = statistics.fmean(x["cross"] for x in r) if r[0]["cross"] >= 0 else math.nan
            print(f"{n:>7} {m:<13} {len(r):>5} {mean('t'):>9.4f} {mean('cpu'):>9.4f} "
                  f"{fmt(mean('ratio'), '9.4f'):>9} "
                  f"{fmt(mean('lratio'), '8.3f'):>8} {fmt(cross, '10.1f'):>10} "
                  f"{fmt(mean('tc'), '8.3f'):>8}", flush=True)


def exact_table(sizes, pattern, d_e):
    print(f"\n{'N':>7} {'method':<11} {'time_s':>8} {'cpu_s':>8} {'matrix_MB':>9}"
          "   (exact methods: n x n)")
    for n in sizes:
        pts = starts(n, 0, d_e)
        ids = list(range(1, n + 1))
        for m in EXACT:
            t, cpu, _ = timed(1, plan, ids, pts, pattern, m, crossings=False)
            print(f"{n:>7} {m:<11} {t:>8.2f} {cpu:>8.2f} {n * n * 8 / 1e6:>9.0f}", flush=True)


def spawn_table(seeds: int):
    from shoal.launch.inputs.scenarios import load
    from shoal.spawn import initial_poses

    print(f"\n{'scenario':<14} {'seeds':>5} {'tolc crossing pairs: mean':>26} {'median':>7} "
          f"{'max':>4} {'runs with any':>13}   (uncross: always 0)")
    for name in ("open-water-10", "swarm-55"):
        counts = []
        for seed in range(seeds):
            s, _ = load(name, seed=seed)
            poses = initial_poses(s)
            pts = np.array([(q.x, q.y) for q in poses])
            pat = make_pattern(s.pattern.kind, s.pattern.d_e, s.pattern.phi_e_deg)
            p = plan([q.id for q in poses], pts, pat, "tolc")
            counts.append(p.crossings)
            assert plan([q.id for q in poses], pts, pat, "tolc-uncross").crossings == 0
        print(f"{name:<14} {seeds:>5} {statistics.fmean(counts):>26.2f} "
              f"{statistics.median(counts):>7.1f} {max(counts):>4} "
              f"{sum(c > 0 for c in counts) / seeds:>12.0%}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10,100,1000,10000,100000")
    ap.add_argument("--exact-max", type=int, default=3000,
                    help="largest N for the exact methods in the main table (3000)")
    ap.add_argument("--count-max", type=int, default=100_000,
                    help="largest N at which plain tolc's crossings are counted (100000)")
    ap.add_argument("--uncross-max", type=int, default=10_000,
                    help="largest N for tolc-uncross in the main table (10000)")
    ap.add_argument("--exact-sizes", default="1000,2000,4000,6000")
    ap.add_argument("--spawn-seeds", type=int, default=200)
    ap.add_argument("--d-e", type=float, default=3.5)
    ap.add_argument("--phi-e", type=float, default=30.0)
    a = ap.parse_args()
    pattern = make_pattern("pyramid", a.d_e, a.phi_e)
    main_table([int(s) for s in a.sizes.split(",") if s], pattern, a.d_e, a.exact_max,
               a.count_max, a.uncross_max)
    sizes = [int(s) for s in a.exact_sizes.split(",") if s and int(s) <= EXACT_MAX]
    if sizes:
        exact_table(sizes, pattern, a.d_e)
    if a.spawn_seeds:
        spawn_table(a.spawn_seeds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
