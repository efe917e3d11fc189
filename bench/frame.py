"""Common-frame solve: wall time and accuracy against swarm size.

    /work/venv/bin/python bench/frame.py [--sizes 10 100 1000 10000]

Random swarms at a density where each vehicle sees about 8 others within camera range
(7 m, 70 % of the pairs in range perceived), Gaussian measurement noise sigma = 0.1 m per
axis, plus one misread id (a gross edge) for the robust columns.  Prints n, edges, plain
and robust solve time, RMS position error of each (after the best translation) and
the largest shift the misread edge causes.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.spatial import cKDTree

from shoal import frame
from shoal.rng import stream


def swarm(n: int, seed: int, radius: float = 7.0, p_see: float = 0.7):
    rng = stream(seed, "bench-frame", n)
    side = math.sqrt(n * math.pi * radius**2 / 12.0)      # ~12 in range, ~8 seen
    xy = rng.uniform(0, side, (n, 2))
    pairs = cKDTree(xy).query_pairs(radius, output_type="ndarray")
    both = np.vstack([pairs, pairs[:, ::-1]])
    edges = both[rng.random(len(both)) < p_see]
    return xy, edges, rng


def tables(xy, edges, rng, sigma):
    z = xy[edges[:, 1]] - xy[edges[:, 0]] + rng.normal(0, sigma, (len(edges), 2))
    out: dict[int, list] = {}
    for (i, j), (x, y) in zip(edges, z, strict=True):
        out.setdefault(int(i) + 1, []).append((int(j) + 1, float(x), float(y)))
    return out


def err(sol, xy, ids):
    got = np.array([sol.positions[i] for i in ids])
    d = got - xy[np.array(ids) - 1]
    d -= d.mean(axis=0)
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000])
    ap.add_argument("--sigma", type=float, default=0.1)
    args = ap.parse_args(argv)
    print(f"{'n':>6} {'edges':>7} {'plain_ms':>9} {'robust_ms':>9} {'rms_plain':>9} "
          f"{'rms_robust':>10} {'misread_shift_plain':>19} {'misread_shift_robust':>20}")
    for n in args.sizes:
        xy, edges, rng = swarm(n, 1)
        t = tables(xy, edges, rng, args.sigma)
        ids = sorted({int(v) + 1 for v in edges.ravel()} | set(t))
        bad = {i: list(r) for i, r in t.items()}
        i = ids[0]
        # the victim must be seen at least 3 times, else the wrong edge is as credible as
        # the right one (docs/frame.md)
        seen = np.bincount(edges.ravel(), minlength=n)
        dist = np.hypot(*(xy - xy[bad[i][0][0] - 1]).T)
        far = int(np.argmax(np.where(seen >= 3, dist, -1.0))) + 1
        bad[i].append((far, *bad[i][0][1:]))                  # i's sighting under the wrong id
        t0 = time.perf_counter()
        plain = frame.solve(t)
        t1 = time.perf_counter()
        robust = frame.solve(bad, robust=True)
        t2 = time.perf_counter()
        plain_bad = frame.solve(bad)
        ref = np.array([plain.positions[v] for v in ids])

        def shift(s, ref=ref, ids=ids):
            return float(np.max(np.hypot(*(np.array([s.positions[v] for v in ids]) - ref).T)))

        print(f"{n:6d} {len(edges):7d} {1e3 * (t1 - t0):9.1f} {1e3 * (t2 - t1):9.1f} "
              f"{err(plain, xy, ids):9.4f} {err(robust, xy, ids):10.4f} "
              f"{shift(plain_bad):19.3f} {shift(robust):20.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
