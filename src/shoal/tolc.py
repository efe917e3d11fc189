"""TOLC: pattern determination (eq. 5) and the paper's assignment (Alg. 1 lines 7-12).

Pattern pose (eq. 5, Alg. 1 lines 7-8): the pyramid frame's origin is the centroid of the
initial positions ``p_c`` and its +y axis (toward the apex) is the principal eigenvector of
``Cov(p_c)``.  The paper leaves the eigenvector's sign and the degenerate cases open; this
module's rule depends only on the positions (and on ids as the very last tie-break), never on
the coordinate frame or the listing order — see :func:`pattern_pose` and docs/assignment.md.

Assignment (Alg. 1 lines 9-12, Remark 2, Lemma 2), as docs/design.md §5 reads it: split both sets
at the pyramid's y axis into a left and a right half of equal sizes with ``|N_L - N_R| <= 1``,
sort each half top-to-bottom then left-to-right, cut it into consecutive subgroups of two
(the last may hold one), pair subgroup ``k`` of the initial positions with subgroup ``k`` of
the slots, and inside every pair of pairs keep the matching with the smaller summed distance
(Lemma 2; on a tie the smaller longest leg, as Remark 1).  O(n log n): a few sorts.

Comparisons of coordinates and costs are made on values snapped to a grid of
``REL_TOL * scale`` so that exact ties in the geometry (grids, symmetric sets) stay ties after
a rotation has added floating-point noise; ties are then broken by the caller's ``keys``
(vehicle ids), never by list order.
"""

from __future__ import annotations

import math

import numpy as np

#: relative tolerance (of the set's RMS radius) under which two lengths count as equal
REL_TOL = 1e-9
#: relative eigenvalue gap under which Cov(p_c) counts as isotropic
ISO_TOL = 1e-7


def _keys(n: int, keys: np.ndarray | None) -> np.ndarray:
    if keys is None:
        return np.arange(n)
    keys = np.asarray(keys)
    if keys.shape != (n,):
        raise ValueError(f"keys must have shape ({n},), got {keys.shape}")
    return keys


def _lowest_key(candidates: np.ndarray, keys: np.ndarray) -> int:
    """Index of the candidate (boolean mask) with the lowest key."""
    idx = np.flatnonzero(candidates)
    return int(idx[np.argmin(keys[idx])])


def pattern_pose(points: np.ndarray, keys: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Eq. 5: origin (centroid) and the angle (rad, input frame) of the pattern's +y axis.

    Rule for the axis (positions first, ``keys`` — the vehicle ids — last):

    1. ``Cov(p_c)`` anisotropic (relative eigenvalue gap > ``ISO_TOL``): the principal
       eigenvector ``v``, signed so that the third central moment ``mean((q.v)^3)`` is
       positive — the apex points to the sparse, long-tailed side, as in the pyramid itself
       (one slot at the top, wide layers at the bottom).  Symmetric along ``v`` (moment ~ 0,
       e.g. n = 2, collinear symmetric sets): toward the point farthest from the centroid
       along ``v``; among equally far ones, toward the one with the lowest key.
    2. Isotropic (regular polygons, squares, ...): the direction of the radial third moment
       ``mean(q |q|^2)``; if that vanishes too (symmetric isotropic sets), the direction to
       the farthest point from the centroid, lowest key among equals.
    3. All points coincident (n = 1 included): no direction exists; +y of the input frame
       (pi/2).  Rotation is then unobservable, so this cannot break any invariance.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    n = len(p)
    if n == 0:
        raise ValueError("pattern_pose needs at least one point")
    keys = _keys(n, keys)
    c = p.mean(axis=0)
    q = p - c
    r2 = np.einsum("ij,ij->i", q, q)
    scale = math.sqrt(float(r2.mean()))
    if scale <= 1e-12 * (1.0 + float(np.abs(c).max())):
        return c, math.pi / 2
    tol = REL_TOL * scale
    lam, vec = np.linalg.eigh(q.T @ q / n)
    if lam[1] - lam[0] > ISO_TOL * (lam[0] + lam[1]):
        v = vec[:, 1]
        proj = q @ v
        m3 = float(np.mean(proj**3))
        if abs(m3) > tol * scale**2:
            sign = math.copysign(1.0, m3)
        else:
            a = np.abs(proj)
            k = _lowest_key(a >= a.max() - tol, keys)
            sign = math.copysign(1.0, proj[k])
        v = sign * v
    else:
        u = (q * r2[:, None]).mean(axis=0)
        if float(np.hypot(*u)) > tol * scale**2:
            v = u
        else:
            r = np.sqrt(r2)
            v = q[_lowest_key(r >= r.max() - tol, keys)]
    return c, math.atan2(float(v[1]), float(v[0]))


def frame_axes(axis: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (ex, ey) of the pattern frame in the input frame; x is y turned 90 deg CW."""
    ey = np.array([math.cos(axis), math.sin(axis)])
    return np.array([ey[1], -ey[0]]), ey


def to_pattern_frame(points: np.ndarray, origin: np.ndarray, axis: float) -> np.ndarray:
    """Alg. 1 line 9: ``p_c`` expressed in ``o_p x_p y_p``."""
    ex, ey = frame_axes(axis)
    q = np.asarray(points, dtype=float).reshape(-1, 2) - origin
    return np.column_stack([q @ ex, q @ ey])


def from_pattern_frame(xy: np.ndarray, origin: np.ndarray, axis: float) -> np.ndarray:
    """Inverse of :func:`to_pattern_frame`."""
    ex, ey = frame_axes(axis)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return origin + xy[:, :1] * ex + xy[:, 1:] * ey


def snap(values: np.ndarray, tol: float) -> np.ndarray:
    """Values on a grid of ``tol`` (as floats holding integers), for tie-robust comparisons."""
    return np.round(np.asarray(values, dtype=float) / tol)


def _halves(xy: np.ndarray, keys: np.ndarray, n_left: int, tol: float):
    """Alg. 1 line 10 + Remark 2: indices of the left and right halves, each sorted
    top-to-bottom then left-to-right (line 11)."""
    sx, sy = snap(xy[:, 0], tol), snap(xy[:, 1], tol)
    by_x = np.lexsort((keys, sy, sx))           # the n_left leftmost go left: fine-tuning
    left, right = by_x[:n_left], by_x[n_left:]  # moves the points nearest the y axis;
    # on the axis itself the lower ones go left, as the slot left of a pyramid's axis is
    # the lower one (n = 2: the apex is right of the follower)

    def rows(idx):
        return idx[np.lexsort((keys[idx], sx[idx], -sy[idx]))]

    return rows(left), rows(right)


def _pair_up(p: np.ndarray, f: np.ndarray, tol: float) -> np.ndarray:
    """Alg. 1 line 12 in one half: rank-matched subgroups of two, Lemma 2 inside each.

    ``p`` and ``f`` are the half's initial positions and slots, both sorted; returns, for each
    row of ``p``, the row of ``f`` it takes."""
    m = len(p)
    match = np.arange(m)
    a, b = np.arange(0, m - 1, 2), np.arange(1, m, 2)
    if len(a) == 0:
        return match

    def d(u, v):
        return np.hypot(*(u - v).T)

    d_aa, d_bb, d_ab, d_ba = d(p[a], f[a]), d(p[b], f[b]), d(p[a], f[b]), d(p[b], f[a])
    straight, crossed = snap(d_aa + d_bb, tol), snap(d_ab + d_ba, tol)
    longest_s, longest_c = snap(np.maximum(d_aa, d_bb), tol), snap(np.maximum(d_ab, d_ba), tol)
    swap = (crossed < straight) | ((crossed == straight) & (longest_c < longest_s))
    match[a[swap]], match[b[swap]] = b[swap], a[swap]
    return match


def tolc_assign(
    points_in_pattern_frame: np.ndarray, slots_xy: np.ndarray, keys: np.ndarray | None = None
) -> np.ndarray:
    """TOLC's assignment (Alg. 1 lines 9-12, Remark 2): ``perm[i]`` = ord of vehicle ``i``.

    Both sets are in the pattern frame (the caller centres the slots on the points' centroid).
    ``keys`` (default: row order) break exact ties; pass vehicle ids for an assignment that
    does not depend on the listing order.  Balancing (Remark 2): the left half takes
    ``N_L = #(x < 0)`` of the initial positions, clamped to ``floor(n/2) .. ceil(n/2)``, and
    both sets give their ``N_L`` leftmost members to it.
    """
    p = np.asarray(points_in_pattern_frame, dtype=float).reshape(-1, 2)
    f = np.asarray(slots_xy, dtype=float).reshape(-1, 2)
    n = len(p)
    if len(f) != n:
        raise ValueError(f"{n} points but {len(f)} slots")
    keys = _keys(n, keys)
    if n <= 1:
        return np.zeros(n, dtype=np.int64)
    scale = max(float(np.sqrt(np.mean(p**2))), float(np.sqrt(np.mean(f**2))), 1e-300)
    tol = REL_TOL * scale
    natural = int(np.count_nonzero(snap(p[:, 0], tol) < 0))
    n_left = min(max(natural, n // 2), n - n // 2)
    perm = np.empty(n, dtype=np.int64)
    slot_keys = np.arange(n)
    for hp, hf in zip(_halves(p, keys, n_left, tol), _halves(f, slot_keys, n_left, tol),
                      strict=True):
        perm[hp] = hf[_pair_up(p[hp], f[hf], tol)]
    return perm
