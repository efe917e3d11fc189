"""Pure numpy geometry of the scenario's ``[[obstacles]]`` (no pymunk).

Used where the core must reason about obstacles without the physics engine: the spawn
check of Assumption 1 (a camera line of sight is clear of rocks) and the spawn overlap
test.  Everything is vectorised over many segments / points at once.

An obstacle is a ``shoal.scenario.Obstacle``: a circle or a simple polygon (convex or not;
the tests here do not need convexity).
"""

from collections.abc import Sequence

import numpy as np

from .scenario import Obstacle


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def points_in_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Crossing-number test; ``points`` (M, 2), ``poly`` (E, 2) -> bool (M,)."""
    px, py = points[:, 0:1], points[:, 1:2]
    ax, ay = poly[:, 0], poly[:, 1]
    bx, by = np.roll(ax, -1), np.roll(ay, -1)
    straddle = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = ax + (py - ay) * (bx - ax) / (by - ay)
    hits = straddle & (px < xint)
    return (np.count_nonzero(hits, axis=1) % 2) == 1


def point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point (M, 2) to each segment a[k]-b[k] (E, 2) -> (M, E)."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    rel = points[:, None, :] - a[None, :, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(dd > 0, np.einsum("mej,ej->me", rel, d) / dd, 0.0)
    u = np.clip(u, 0.0, 1.0)
    near = a[None] + u[..., None] * d[None]
    return np.linalg.norm(points[:, None, :] - near, axis=-1)


def signed_clearance(points: np.ndarray, obstacles: Sequence[Obstacle]) -> np.ndarray:
    """Distance of each point (M, 2) to the nearest obstacle surface; negative inside one.

    ``inf`` when there are no obstacles.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.full(len(points), np.inf)
    for ob in obstacles:
        if ob.circle is not None:
            c = np.asarray(ob.circle.center, dtype=float)
            d = np.linalg.norm(points - c, axis=1) - ob.circle.radius
        else:
            poly = np.asarray(ob.polygon, dtype=float)
            d = point_segment_distance(points, poly, np.roll(poly, -1, axis=0)).min(axis=1)
            d = np.where(points_in_polygon(points, poly), -d, d)
        out = np.minimum(out, d)
    return out


def _segments_cross(p0, p1, a, b) -> np.ndarray:
    """Do segments p0[m]-p1[m] (M, 2) and edges a[e]-b[e] (E, 2) intersect? -> (M, E)."""
    r = (p1 - p0)[:, None, :]
    s = (b - a)[None, :, :]
    qp = a[None, :, :] - p0[:, None, :]
    den = _cross(r[..., 0], r[..., 1], s[..., 0], s[..., 1])
    t_num = _cross(qp[..., 0], qp[..., 1], s[..., 0], s[..., 1])
    u_num = _cross(qp[..., 0], qp[..., 1], r[..., 0], r[..., 1])
    parallel = np.abs(den) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        t = t_num / den
        u = u_num / den
    hit = ~parallel & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    # collinear overlapping segments count as blocked
    colinear = parallel & (np.abs(t_num) < 1e-12)
    if colinear.any():
        rr = np.einsum("mej,mej->me", r, r)
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = np.einsum("mej,mej->me", qp, r) / rr
            t1 = t0 + np.einsum("mej,mej->me", np.broadcast_to(s, qp.shape), r) / rr
        lo, hi = np.minimum(t0, t1), np.maximum(t0, t1)
        hit |= colinear & (hi >= 0) & (lo <= 1)
    return hit


def segments_blocked(p0: np.ndarray, p1: np.ndarray, obstacles: Sequence[Obstacle]) -> np.ndarray:
    """Is the straight segment p0[m] -> p1[m] cut by any obstacle? -> bool (M,).

    A segment is blocked when it passes through a circle (distance from the centre below the
    radius) or crosses / lies inside a polygon.  Touching counts as blocked.
    """
    p0 = np.asarray(p0, dtype=float).reshape(-1, 2)
    p1 = np.asarray(p1, dtype=float).reshape(-1, 2)
    out = np.zeros(len(p0), dtype=bool)
    for ob in obstacles:
        if ob.circle is not None:
            c = np.asarray(ob.circle.center, dtype=float)[None]
            d = point_segment_distance(c, p0, p1)[0]
            out |= d <= ob.circle.radius
        else:
            poly = np.asarray(ob.polygon, dtype=float)
            cross = _segments_cross(p0, p1, poly, np.roll(poly, -1, axis=0)).any(axis=1)
            inside = points_in_polygon(p0, poly) | points_in_polygon(p1, poly)
            out |= cross | inside
    return out
