"""Keeping a planned pattern clear of hulls that hold no slot (a killed vehicle's hull).

The paper has no kills: every vehicle it sees is a member, so TOLC (eq. 5) places the pattern
on the members' positions alone.  After a kill the dead hull stays where it stopped, and a
slot of the rebuilt pattern can lie on it (docs/reliability.md measured it).  Rule (a
deviation, docs/vehicle.md): translate the whole pattern by the *smallest* offset ``t`` that
keeps every slot at least ``clearance`` from every such hull,

    minimise |t|  subject to  |s_k + t - h_m| >= clearance  for every slot k and hull m,

i.e. the point of least norm outside the union of the open disks of radius ``clearance``
centred on ``c_km = h_m - s_k``.  That point is 0 (no disk contains the origin: the plan does
not move), or lies on a disk's boundary: the boundary point nearest the origin of one disk,
or an intersection of two boundaries.  :func:`clear_offset` tries exactly these candidates
(pairs only of disks closer than ``2 clearance``, shoal.graphs: numpy, no scipy) and keeps the feasible one
of least norm; exact ties go to the smallest snapped (x, y).

Determinism: the result depends on the sets only (not their order), and the caller passes
the slots and hulls in the pattern frame, which moves with a rigid motion of the scene
(eq. 5), so the offset is the same after any rotation + translation of the input.
"""

from __future__ import annotations

import numpy as np

from shoal.graphs import nearest_dist, pairs_within

#: a disk centre closer than this to the origin counts as on it (m)
SNAP_M = 1e-9
#: candidates are compared on a grid of this many metres (order- and rotation-robust ties)
TIE_M = 1e-6
#: directions tried on a disk centred on the origin (a hull right on a slot), pattern frame
_DEGENERATE_DIRS = 16


def _nearest_points(c: np.ndarray, r: float) -> np.ndarray:
    """Each disk's boundary point nearest the origin; for a disk centred on the origin,
    ``_DEGENERATE_DIRS`` fixed directions (+x first, counter-clockwise)."""
    n = np.hypot(c[:, 0], c[:, 1])
    ok = n > SNAP_M
    out = [c[ok] - r * c[ok] / n[ok, None]]
    if not ok.all():
        a = np.arange(_DEGENERATE_DIRS) * (2 * np.pi / _DEGENERATE_DIRS)
        ring = r * np.column_stack([np.cos(a), np.sin(a)])
        out.append((c[~ok][:, None, :] + ring[None]).reshape(-1, 2))
    return np.vstack(out)


def _intersections(c: np.ndarray, r: float) -> np.ndarray:
    """Both intersection points of every pair of boundaries that cross (vectorised)."""
    pairs = pairs_within(c, 2 * r * (1 - 1e-12))
    if not len(pairs):
        return np.zeros((0, 2))
    a, b = c[pairs[:, 0]], c[pairs[:, 1]]
    d = b - a
    dist = np.hypot(d[:, 0], d[:, 1])
    keep = dist > SNAP_M  # coincident disks have no intersection of their own
    a, d, dist = a[keep], d[keep], dist[keep]
    mid = a + 0.5 * d
    h = np.sqrt(np.maximum(r * r - (0.5 * dist) ** 2, 0.0))
    perp = np.column_stack([-d[:, 1], d[:, 0]]) / dist[:, None]
    return np.vstack([mid + h[:, None] * perp, mid - h[:, None] * perp])


def clear_offset(slots, hulls, clearance: float, max_norm: float | None = None
                 ) -> np.ndarray:
    """The smallest translation of ``slots`` (k, 2) that keeps each of them ``clearance``
    from every point of ``hulls`` (m, 2) (module doc); ``(0, 0)`` when they already are (or
    there are no hulls).  Pass both in the pattern frame for rotation invariance.

    ``max_norm``: only moves up to that long are of interest.  Disks farther than
    ``clearance + max_norm`` from the origin hold no such move and are left out, which is
    exact: an answer of at most ``max_norm`` is the same as over every disk, a longer one
    means the true answer is longer too.  Keeps many rock points cheap."""
    s = np.asarray(slots, dtype=float).reshape(-1, 2)
    h = np.asarray(hulls, dtype=float).reshape(-1, 2)
    if clearance < 0 or not np.isfinite(clearance):
        raise ValueError(f"clearance must be finite and >= 0, got {clearance}")
    if not len(s) or not len(h) or clearance == 0:
        return np.zeros(2)
    if not (np.isfinite(s).all() and np.isfinite(h).all()):
        raise ValueError("slots and hulls must be finite")
    c = (h[None, :, :] - s[:, None, :]).reshape(-1, 2)
    if max_norm is not None:
        c = c[np.hypot(c[:, 0], c[:, 1]) < clearance + float(max_norm)]
        if not len(c):
            return np.zeros(2)
    tol = clearance * 1e-9 + SNAP_M
    if nearest_dist(c, np.zeros((1, 2)))[0] >= clearance - tol:
        return np.zeros(2)
    cand = np.vstack([_nearest_points(c, clearance), _intersections(c, clearance)])
    gap = nearest_dist(c, cand)
    cand = cand[gap >= clearance - tol]
    if not len(cand):  # cannot happen (module doc); be safe: leave the plan where it is
        return np.zeros(2)
    g = np.round(cand / TIE_M)
    norm = np.round(np.hypot(cand[:, 0], cand[:, 1]) / TIE_M)
    best = np.lexsort((g[:, 1], g[:, 0], norm))[0]
    return cand[best].copy()
