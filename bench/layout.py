"""Scenario geometry across seeds: do the rocks hamper legs, and do they sit on slots?

    python bench/layout.py paper-matlab-10 reef-10 --seeds 1-20 [--set k=v ...]

For every seed: the noise-free plan (true spawn positions -> ``shoal.assign.plan``), the
number of straight legs that pass an obstacle closer than the transit's hamper corridor
(half a hull width + 0.25 m: hampered on the way), and the smallest
clearance between a slot and an obstacle surface (negative: a slot inside a rock).  A slot
closer than a hull plus ~0.5 m to a rock cannot be reached exactly (TOLC does not know the
rocks; docs/performance.md "blocked slots"), so a scenario meant to reach the paper's bounds
keeps that clearance positive for its seeds while still cutting some legs.
"""

from __future__ import annotations

import argparse

import numpy as np

from shoal import assign, obstacles, pattern, spawn
from shoal.launch.inputs import scenarios
from shoal.vehicle.motion import CORRIDOR_MARGIN_M

#: a slot closer than this to a rock surface counts as blocked (hull half-diagonal + margin)
BLOCKED_M = 0.6


def seeds_of(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def layout(name: str, seed: int, sets: list[str]) -> tuple[int, float, int]:
    s, _ = scenarios.load(name, sets, seed=seed)
    poses = spawn.initial_poses(s)
    ids = [p.id for p in poses]
    pts = np.array([[p.x, p.y] for p in poses])
    pat = pattern.make_pattern(s.pattern.kind, s.pattern.d_e, s.pattern.phi_e_deg)
    plan = assign.plan(ids, pts, pat, s.strategy.assignment)
    goals = np.array([plan.slot_of(i) for i in ids])
    half = s.vehicle.width_m / 2 + CORRIDOR_MARGIN_M  # the transit's hamper corridor
    t = np.linspace(0.0, 1.0, 60)[None, :, None]
    path = (pts[:, None] + t * (goals - pts)[:, None]).reshape(-1, 2)
    gap = obstacles.signed_clearance(path, s.obstacles).reshape(len(ids), -1).min(axis=1)
    cut = int((gap < half).sum())
    clear = obstacles.signed_clearance(goals, s.obstacles)
    return cut, float(clear.min()), int((clear < BLOCKED_M).sum())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="+")
    p.add_argument("--seeds", default="1-20")
    p.add_argument("--set", action="append", default=[])
    a = p.parse_args()
    print(f"{'scenario':>16} {'seed':>4} {'legs cut':>8} {'min slot clear m':>16} "
          f"{'slots blocked':>13}")
    for name in a.names:
        rows = [layout(name, sd, a.set) for sd in seeds_of(a.seeds)]
        for sd, (cut, clear, nb) in zip(seeds_of(a.seeds), rows, strict=True):
            print(f"{name:>16} {sd:>4} {cut:>8} {clear:>16.2f} {nb:>13}")
        cuts = np.array([r[0] for r in rows])
        nbs = np.array([r[2] for r in rows])
        print(f"{name:>16}  all: legs cut mean {cuts.mean():.1f}, seeds with a cut leg "
              f"{(cuts > 0).mean():.0%}, seeds with a blocked slot {(nbs > 0).mean():.0%}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
