"""The pattern's pose with the known rocks in mind (issue #14; a deviation from eq. 5).

Eq. 5 places the pyramid on the members' positions alone (:func:`shoal.tolc.pattern_pose`).
With rocks in the agreed tables (:mod:`shoal.vehicle.rocks`) a slot of that pose can lie on
or beside a rock; before #14 the plan then moved the pattern by the least translation that
cleared them (at most :func:`shoal.vehicle.rocks.max_shift`), and left the rocks to the
loops when no such move existed (``strategy.rocks = "shift"`` keeps that reading).

Rule (``strategy.rocks = "share"``):

* eq. 5's pose is kept, bit for bit, whenever no known rock lies within the clearance of
  one of its slots (:func:`needs_pose`): open water plans as the paper does;
* when the least translation of eq. 5's pose (at most ``shift``) clears them, that pose is
  kept (the rule before #14: paper-blender-6, whose rocks are within reach of a slot, keeps
  its plan bit for bit; the least change of eq. 5 that clears the rocks);
* otherwise (rocks inside the pattern: before #14 they were left to the loops) the pose is
  chosen among :data:`TURNS_DEG` rotations of eq. 5's pattern frame
  about the members' centroid, each with the least translation (at most ``shift``) that
  keeps every slot ``clearance`` off every known rock and slot-less hull
  (:func:`shoal.clearing.clear_offset`); of the poses that exist, the one whose assignment
  has the shortest longest leg, then the shortest total, then the smallest turn;
* if none exists, eq. 5's pose with the old rule (:func:`shoal.vehicle.planning._clear`).

Determinism: everything is in eq. 5's pattern frame, which moves with a rigid motion of
the world, and the inputs are sets (sorted ids, rock points reduced per grid cell in
coordinate order), so every member computes the same pose from the same agreed tables and
a rigidly moved world gets the moved plan.  Lengths are compared on a :data:`TIE_M` grid.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from shoal.clearing import clear_offset
from shoal.graphs import nearest_dist
from shoal.tolc import to_pattern_frame

from . import rocks

#: turns of the pattern frame tried (deg, counter-clockwise); 0 first (eq. 5)
TURNS_DEG = tuple(float(t) for t in range(0, 360, 15))
#: lengths closer than this count as equal when poses are compared (m)
TIE_M = 1e-6


def needs_pose(slots: np.ndarray, points: np.ndarray, clearance: float) -> bool:
    """Is any known rock point within ``clearance`` of a slot (eq. 5's pose not clear)?"""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if not len(p):
        return False
    return bool(np.any(nearest_dist(p, np.asarray(slots, dtype=float)) < clearance))


def _offset(p, points: np.ndarray, clearance: float, shift: float):
    """The pattern-frame move of plan ``p`` off ``points`` (as planning._offset)."""
    if not len(points):
        return (0.0, 0.0)
    axis = np.radians(p.axis_deg)
    s = to_pattern_frame(np.asarray(p.slots, dtype=float), p.origin, axis)
    h = to_pattern_frame(np.asarray(points, dtype=float), p.origin, axis)
    t = clear_offset(s - s.mean(axis=0), h - s.mean(axis=0), clearance, shift)
    return float(t[0]), float(t[1])


def turned(plan: Callable, dead: np.ndarray, rock: np.ndarray, clearance: float,
           shift: float):
    """(plan, pattern-frame offset, rock points cleared) of the best turned pose, or None
    when no turn has a clearing move of at most ``shift`` (module doc).

    ``plan(turn_deg=, offset=)`` plans the members on the pattern turned by ``turn_deg``
    from eq. 5's axis and moved by ``offset`` in that turned frame."""
    best, key = None, None
    for k, turn in enumerate(TURNS_DEG):
        p0 = plan(turn_deg=turn, offset=(0.0, 0.0))
        near = rocks.relevant(rock, p0.slots, clearance, shift)
        obstacles = np.vstack([dead, near])
        off = _offset(p0, obstacles, clearance, shift)
        if np.hypot(*off) > shift:
            continue
        p = p0 if off == (0.0, 0.0) else plan(turn_deg=turn, offset=off)
        if len(obstacles) and nearest_dist(obstacles, p.slots).min() < clearance * (1 - 1e-9):
            continue  # cannot happen (clear_offset is exact); be safe
        score = (round(p.longest / TIE_M), round(p.total / TIE_M), k)
        if key is None or score < key:
            best, key = (p, off, near), score
    return best
