"""CPU of the right-of-way schedule (shoal.vehicle.rightofway, ``strategy.crossing =
"priority"``), which every member computes once per plan, in its own process.

    python bench/schedule.py                       # N = 10, 21, 31, 55, 100; seeds 1-3
    python bench/schedule.py --sizes 21,55 --seeds 1-5

Each case: N starts uniform in a square of 27 m^2 per vehicle (as swarm-55), the pyramid
of swarm-55 (d_e 3.5 m, phi_e 30 deg) placed and assigned by TOLC (eq. 5, Alg. 1), no
rocks; the table gives the CPU seconds (``time.process_time``) of one ``schedule`` call
(memo cleared), the members that wait, step aside, or stay unresolved.  With 2 cores
shared by N processes that plan at the same time, the wall time of the plan step is about
N / 2 times this.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from shoal import assign, scenario
from shoal.pattern import make_pattern
from shoal.vehicle import rightofway as row
from shoal.vehicle.planning import EpochPlan


def case(n: int, seed: int):
    rng = np.random.default_rng(seed)
    h = 2.6 * math.sqrt(n)
    pts = rng.uniform(-h, h, (n, 2))
    ids = tuple(range(1, n + 1))
    p = assign.plan(ids, pts, make_pattern("pyramid", 3.5, 30.0), "tolc", crossings=False)
    slot = {v: tuple(map(float, p.slot_of(v))) for v in ids}
    pos = {v: tuple(map(float, pts[v - 1])) for v in ids}
    plan = EpochPlan(epoch=(0, 0), digest=1, members=ids, unplaced=(), positions=pos,
                     ord_of=dict(p.ord_of), slot=slot,
                     parent={v: p.parent_id(v) for v in ids}, axis_deg=p.axis_deg,
                     legs=dict(p.legs))
    sc = scenario.from_dict({"name": "bench", "seed": seed,
                             "swarm": {"count": n, "positions": [[0.0, 0.0, 0.0]] * n}})
    return plan, sc


def seeds(text: str) -> list[int]:
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10,21,31,55,100")
    ap.add_argument("--seeds", default="1-3", type=seeds)
    args = ap.parse_args()
    print(f"{'N':>4} {'seed':>4} {'CPU s':>7} {'wait':>5} {'step':>5} {'unres':>5}")
    for n in map(int, args.sizes.split(",")):
        for s in args.seeds:
            plan, sc = case(n, s)
            row._memo.clear()
            t0 = time.process_time()
            turns = row.schedule(plan, sc, 0.5)
            cpu = time.process_time() - t0
            print(f"{n:>4} {s:>4} {cpu:>7.2f} {sum(t.wait_s > 0 for t in turns.values()):>5} "
                  f"{sum(t.via is not None for t in turns.values()):>5} "
                  f"{sum(t.unresolved for t in turns.values()):>5}", flush=True)


if __name__ == "__main__":
    main()
