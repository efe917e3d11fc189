"""Crossing legs: the pair predicate and an exact, grid-indexed count.

A *leg* is the straight trajectory ``start -> goal`` of one vehicle.  Two legs **cross** when
swapping their goals would strictly improve the pair — precisely:

* legs with the same start or the same goal never cross (the swap changes nothing);
* not collinear: the closed segments share a point (a proper crossing, a T-junction — one
  vehicle's start or goal on the other's path — or a shared endpoint).  Then the swap
  strictly shortens the pair (triangle inequality through the shared point);
* collinear (all four endpoints on one line; a zero-length leg on the other leg's line
  included): the intervals share a point and the swap shortens the summed length, or keeps
  it and shortens the longer leg.  This is Remark 1 of the paper: two aligned legs that
  overlap head-to-tail in the same direction are *not* inter-crossing (``sum`` equal, ``max``
  already the smaller), nested or opposed ones are.

So every crossing pair can be swapped to a pair that is better in (total, then sum of squared
lengths), which is what makes the uncrossing pass (:mod:`shoal.uncross`) terminate.  The
predicates are exact up to ``REL_EPS`` of the configuration's size (points closer than that
to a line count as on it); the tests compare them with an exact rational oracle.

The index: a uniform grid; every leg is registered in each cell its ``eps``-neighbourhood
touches (column by column, vectorised).  Two legs that share a point share a cell, so the
candidate pairs are those sharing a cell; each pair is generated from its lower-numbered (or
its dirty) member only and de-duplicated per chunk, so the count is exact.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

#: relative tolerance (of the extent of all endpoints) of the predicates
REL_EPS = 1e-9
#: candidate pairs handled per vectorised chunk
CHUNK = 2_000_000
#: below this many legs the all-pairs check is faster than the grid
SMALL = 48
#: count_crossings with a limit: the grid's cells this many times coarser.  It stops at the
#: limit, so building the index dominates: at 10^5 vehicles with long TOLC legs the default
#: cells took 6-11 s to build on the (loaded) test machine, 16x coarser 0.1-0.3 s
#: (bench/plan.py); below the limit the count is exact with any cell size, only the
#: candidate pairs are more
LIMIT_COARSEN = 16.0
#: ... after a first pass of at most this many pairs (the first legs against all later
#: ones): where crossings are dense (random spawns at 10^5 vehicles: ~10^8 of them) it
#: finds the limit before any index is built
PREFIX_BUDGET, PREFIX_CHUNK = 500_000, 1_000_000


def _cross(ux, uy, vx, vy):
    return ux * vy - uy * vx


def pair_gain(a0, a1, b0, b1):
    """(drop of the summed length, drop of the summed squared length) if goals are swapped."""
    def d(p, q):
        return np.hypot(p[:, 0] - q[:, 0], p[:, 1] - q[:, 1])

    la, lb, na, nb = d(a0, a1), d(b0, b1), d(a0, b1), d(b0, a1)
    return (la + lb) - (na + nb), (la**2 + lb**2) - (na**2 + nb**2)


def legs_cross(a0, a1, b0, b1, eps: float) -> np.ndarray:
    """Vectorised predicate: do legs ``a0->a1`` and ``b0->b1`` (rows) cross (module doc)?

    Fast path: pairs whose four endpoints all lie farther than ``eps`` from the other leg's
    line cross exactly when each leg separates the other's endpoints; only the few pairs
    with an endpoint near a line (touching, collinear, shared endpoints) take the full test."""
    a0, a1, b0, b1 = (np.asarray(v, dtype=float).reshape(-1, 2) for v in (a0, a1, b0, b1))
    ax, ay = a1[:, 0] - a0[:, 0], a1[:, 1] - a0[:, 1]
    bx, by = b1[:, 0] - b0[:, 0], b1[:, 1] - b0[:, 1]
    dx, dy = b0[:, 0] - a0[:, 0], b0[:, 1] - a0[:, 1]
    o1 = _cross(ax, ay, dx, dy)
    o2 = _cross(ax, ay, b1[:, 0] - a0[:, 0], b1[:, 1] - a0[:, 1])
    o3 = _cross(bx, by, -dx, -dy)
    o4 = _cross(bx, by, a1[:, 0] - b0[:, 0], a1[:, 1] - b0[:, 1])
    ta, tb = eps * np.hypot(ax, ay), eps * np.hypot(bx, by)
    near = ((np.abs(o1) <= ta) | (np.abs(o2) <= ta) | (np.abs(o3) <= tb) | (np.abs(o4) <= tb))
    out = ~near & ((o1 < 0) != (o2 < 0)) & ((o3 < 0) != (o4 < 0))
    k = np.flatnonzero(near)
    if len(k):
        out[k] = _legs_cross_full(a0[k], a1[k], b0[k], b1[k], eps)
    return out


def _legs_cross_full(a0, a1, b0, b1, eps: float) -> np.ndarray:
    """The predicate with tolerant signs, touching and collinear cases (module doc)."""
    ax, ay = a1[:, 0] - a0[:, 0], a1[:, 1] - a0[:, 1]
    bx, by = b1[:, 0] - b0[:, 0], b1[:, 1] - b0[:, 1]
    la, lb = np.hypot(ax, ay), np.hypot(bx, by)

    def side(o, length):
        return np.where(np.abs(o) <= eps * length, 0, np.sign(o))

    s1 = side(_cross(ax, ay, b0[:, 0] - a0[:, 0], b0[:, 1] - a0[:, 1]), la)
    s2 = side(_cross(ax, ay, b1[:, 0] - a0[:, 0], b1[:, 1] - a0[:, 1]), la)
    s3 = side(_cross(bx, by, a0[:, 0] - b0[:, 0], a0[:, 1] - b0[:, 1]), lb)
    s4 = side(_cross(bx, by, a1[:, 0] - b0[:, 0], a1[:, 1] - b0[:, 1]), lb)
    on_a = (la > eps) & (s1 == 0) & (s2 == 0)            # b's endpoints on a's line
    on_b = ~on_a & (lb > eps) & (s3 == 0) & (s4 == 0)    # a's endpoints on b's line
    collinear = on_a | on_b
    general = ~collinear & ((la > eps) | (lb > eps)) & (s1 * s2 <= 0) & (s3 * s4 <= 0)
    # collinear case in 1-D along the carrying line
    ux = np.where(on_a, ax, bx) / np.where(on_a, la, np.maximum(lb, 1e-300))
    uy = np.where(on_a, ay, by) / np.where(on_a, la, np.maximum(lb, 1e-300))
    t_a0 = np.zeros_like(ux)
    t_a1 = ux * ax + uy * ay
    t_b0 = ux * (b0[:, 0] - a0[:, 0]) + uy * (b0[:, 1] - a0[:, 1])
    t_b1 = ux * (b1[:, 0] - a0[:, 0]) + uy * (b1[:, 1] - a0[:, 1])
    meet = (np.maximum(np.minimum(t_a0, t_a1), np.minimum(t_b0, t_b1))
            <= np.minimum(np.maximum(t_a0, t_a1), np.maximum(t_b0, t_b1)) + eps)
    old_a, old_b = np.abs(t_a1 - t_a0), np.abs(t_b1 - t_b0)
    new_a, new_b = np.abs(t_b1 - t_a0), np.abs(t_a1 - t_b0)
    old_s, new_s = old_a + old_b, new_a + new_b
    better = (new_s < old_s - eps) | (
        (new_s <= old_s + eps) & (np.maximum(new_a, new_b) < np.maximum(old_a, old_b) - eps))
    same = (np.max(np.abs(a0 - b0), axis=1) <= eps) | (np.max(np.abs(a1 - b1), axis=1) <= eps)
    return ~same & (general | (collinear & meet & better))


def extent_eps(*arrays: np.ndarray) -> float:
    """The predicates' absolute tolerance for a set of endpoints."""
    pts = np.concatenate([np.asarray(a, dtype=float).reshape(-1, 2) for a in arrays])
    if len(pts) == 0:
        return REL_EPS
    span = float(np.max(pts.max(axis=0) - pts.min(axis=0)))
    return REL_EPS * max(span, float(np.abs(pts).max()) * 1e-6, 1e-12)


class SegmentGrid:
    """Uniform grid over legs; yields de-duplicated candidate pairs (legs sharing a cell)."""

    def __init__(self, starts: np.ndarray, goals: np.ndarray, eps: float,
                 cell: float | None = None, coarsen: float = 1.0):
        self.starts, self.goals, self.eps = starts, goals, eps
        self.n = n = len(starts)
        lo = np.minimum(starts, goals).min(axis=0) - 2 * eps
        self.origin = lo
        if cell is None:
            span = np.maximum(np.maximum(starts, goals).max(axis=0) + 2 * eps - lo, 1e-300)
            spacing = math.sqrt(float(span[0] * span[1]) / n) if n else 1.0
            mean_len = float(np.mean(np.hypot(*(goals - starts).T))) if n else 0.0
            cell = coarsen * max(spacing, mean_len / 64.0, float(span.max()) / 4096.0, 1e-12)
        self.h = cell
        seg, cx, cy = self._rasterise()
        self.ny = int(cy.max()) + 1 if len(cy) else 1
        cid = cx * self.ny + cy
        order = np.lexsort((seg, cid))
        self.seg, self.cid = seg[order], cid[order]
        bounds = np.flatnonzero(np.diff(self.cid)) + 1
        starts_ = np.concatenate([[0], bounds])
        ends_ = np.concatenate([bounds, [len(self.cid)]])
        sizes = ends_ - starts_
        self.cell_start = np.repeat(starts_, sizes)
        self.cell_end = np.repeat(ends_, sizes)

    def _rasterise(self):
        """(segment, column, row) of every cell touched by a leg's eps-neighbourhood."""
        h, eps = self.h, self.eps
        p = self.starts - self.origin
        q = self.goals - self.origin
        flip = p[:, 0] > q[:, 0]
        p, q = np.where(flip[:, None], q, p), np.where(flip[:, None], p, q)
        c0 = np.floor((p[:, 0] - eps) / h).astype(np.int64)
        c1 = np.floor((q[:, 0] + eps) / h).astype(np.int64)
        ncol = c1 - c0 + 1
        seg = np.repeat(np.arange(self.n), ncol)
        col = np.arange(len(seg)) - np.repeat(np.cumsum(ncol) - ncol, ncol) + np.repeat(c0, ncol)
        x0, y0, x1, y1 = p[seg, 0], p[seg, 1], q[seg, 0], q[seg, 1]
        xa = np.maximum(x0, col * h - eps)
        xb = np.minimum(x1, (col + 1) * h + eps)
        dx = x1 - x0
        slope = np.divide(y1 - y0, dx, out=np.zeros_like(dx), where=dx > 0)
        ya = np.where(dx > 0, y0 + slope * (xa - x0), y0)
        yb = np.where(dx > 0, y0 + slope * (xb - x0), y1)
        r0 = np.floor((np.minimum(ya, yb) - eps) / h).astype(np.int64)
        r1 = np.floor((np.maximum(ya, yb) + eps) / h).astype(np.int64)
        r0 = np.maximum(r0, 0)
        nrow = r1 - r0 + 1
        seg2 = np.repeat(seg, nrow)
        row = np.arange(len(seg2)) - np.repeat(np.cumsum(nrow) - nrow, nrow) + np.repeat(r0, nrow)
        return seg2, np.maximum(np.repeat(col, nrow), 0), row

    def pairs(self, dirty: np.ndarray | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Chunks of unique candidate pairs ``(i, j)``; with ``dirty`` (bool per leg) only the
        pairs with at least one dirty member."""
        pos = np.arange(len(self.seg))
        if dirty is not None:
            pos = pos[dirty[self.seg[pos]]]
        # group the generating incidences by their segment so a pair never spans two chunks
        pos = pos[np.argsort(self.seg[pos], kind="stable")]
        lo = pos + 1 if dirty is None else self.cell_start[pos]
        cnt = self.cell_end[pos] - lo
        if len(pos) == 0 or cnt.sum() == 0:
            return
        src = self.seg[pos]
        first = np.flatnonzero(np.r_[True, src[1:] != src[:-1]])
        before = (np.cumsum(cnt) - cnt)[first]          # pairs generated before each segment
        cuts = first[np.searchsorted(before, np.arange(CHUNK, before[-1] + 1, CHUNK))]
        edges = np.unique(np.r_[0, cuts, len(pos)])
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            yield from self._chunk(src[a:b], lo[a:b], cnt[a:b], dirty)

    def _chunk(self, src, lo, cnt, dirty):
        if cnt.sum() == 0:
            return
        i = np.repeat(src, cnt)
        k = np.arange(len(i)) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(lo, cnt)
        j = self.seg[k]
        keep = j != i
        if dirty is not None:
            keep &= ~dirty[j] | (j > i)
        i, j = i[keep], j[keep]
        code = np.sort(np.minimum(i, j) * self.n + np.maximum(i, j))
        code = code[np.r_[True, code[1:] != code[:-1]]]     # (np.unique hashes: slower)
        yield code // self.n, code % self.n


def _all_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(n, k=1)


def crossing_pairs(starts: np.ndarray, goals: np.ndarray, dirty: np.ndarray | None = None,
                   eps: float | None = None, grid: bool | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """All crossing pairs ``(i, j)``, ``i < j`` (only those touching a ``dirty`` leg if given)."""
    s = np.asarray(starts, dtype=float).reshape(-1, 2)
    g = np.asarray(goals, dtype=float).reshape(-1, 2)
    eps = extent_eps(s, g) if eps is None else eps
    found_i, found_j = [], []
    for i, j in _candidates(s, g, dirty, eps, grid):
        hit = legs_cross(s[i], g[i], s[j], g[j], eps)
        found_i.append(i[hit])
        found_j.append(j[hit])
    if not found_i:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(found_i), np.concatenate(found_j)


def _candidates(s, g, dirty, eps, grid, coarsen: float = 1.0):
    n = len(s)
    if n < 2:
        return
    if grid is False or (grid is None and n < SMALL):
        i, j = _all_pairs(n)
        if dirty is not None:
            keep = dirty[i] | dirty[j]
            i, j = i[keep], j[keep]
        yield i, j
        return
    yield from SegmentGrid(s, g, eps, coarsen=coarsen).pairs(dirty)


def count_crossings(starts: np.ndarray, goals: np.ndarray, grid: bool | None = None,
                    limit: int | None = None) -> int:
    """Exact number of crossing pairs of legs ``starts[i] -> goals[i]`` (module doc).

    Grid-indexed: the work grows with the number of leg pairs passing through a common
    cell, not with n^2 (``grid=False`` forces the all-pairs check, ``True`` the grid).
    ``limit``: stop counting once ``limit`` crossings are found and return ``limit`` (the
    count is then a lower bound: ``shoal plan`` at 10^5 vehicles has ~10^8 of them)."""
    s = np.asarray(starts, dtype=float).reshape(-1, 2)
    g = np.asarray(goals, dtype=float).reshape(-1, 2)
    if s.shape != g.shape:
        raise ValueError(f"starts {s.shape} and goals {g.shape} differ in shape")
    eps = extent_eps(s, g)
    if limit is not None and _prefix_reaches(s, g, eps, limit):
        return int(limit)
    total = 0
    for i, j in _candidates(s, g, None, eps, grid, LIMIT_COARSEN if limit else 1.0):
        total += int(np.count_nonzero(legs_cross(s[i], g[i], s[j], g[j], eps)))
        if limit is not None and total >= limit:
            return int(limit)
    return total


def _prefix_reaches(s, g, eps, limit: int, budget: int = PREFIX_BUDGET) -> bool:
    """Do the first legs, each checked against all later ones (at most ``budget`` pair
    checks, each pair once), cross ``limit`` times already?  Where crossings are dense this
    answers in a fraction of a second, before the grid is built."""
    n, found, done, i = len(s), 0, 0, 0
    chunk = PREFIX_CHUNK // 16  # grows: a dense plan reaches ``limit`` in the first rows
    while i < n - 1 and done < budget:
        rows = max(1, min(n - 1 - i, chunk // max(1, n - i)))
        chunk = min(2 * chunk, PREFIX_CHUNK)
        a = np.repeat(np.arange(i, i + rows), [n - 1 - k for k in range(i, i + rows)])
        b = np.concatenate([np.arange(k + 1, n) for k in range(i, i + rows)])
        found += int(np.count_nonzero(legs_cross(s[a], g[a], s[b], g[b], eps)))
        if found >= limit:
            return True
        done, i = done + len(a), i + rows
    return False
