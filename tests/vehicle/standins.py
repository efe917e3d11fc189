"""Algorithms for the vehicle tests: the project's modules, with a tiny private stand-in for
``shoal.assign.plan`` used only while that module has not landed (never shipped in src/)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from shoal import adwcc, consensus, frame, pattern, tolc
from shoal.vehicle.planning import Algorithms


@dataclass(frozen=True)
class _Plan:
    ids: tuple
    ord_of: dict
    slots: np.ndarray
    parent: tuple
    axis_deg: float
    legs: dict

    def slot_of(self, vid):
        return self.slots[self.ord_of[vid]]

    def parent_id(self, vid):
        p = self.parent[self.ord_of[vid]]
        if p is None:
            return None
        return next(v for v, o in self.ord_of.items() if o == p)


def _plan(ids, points, pat, method):
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    origin, axis = tolc.pattern_pose(pts, np.asarray(ids))
    s = pat.slots(len(ids))
    f = s.xy - s.xy.mean(axis=0)
    slots = tolc.from_pattern_frame(f, origin, axis)
    cost = np.linalg.norm(pts[:, None] - slots[None], axis=2)
    rows, cols = linear_sum_assignment(cost)
    ord_of = {int(ids[r]): int(c) for r, c in zip(rows, cols, strict=True)}
    legs = {}
    for v, o in ord_of.items():
        d = slots[o] - pts[list(ids).index(v)]
        legs[v] = (float(np.hypot(*d)), math.degrees(math.atan2(d[1], d[0])) % 360)
    return _Plan(tuple(ids), ord_of, slots, s.parent, math.degrees(axis), legs)


def algorithms() -> Algorithms:
    try:
        from shoal import assign
        plan = assign.plan
    except ImportError:
        plan = _plan
    return Algorithms(frame.solve, frame.DisconnectedError, pattern.make_pattern, plan,
                      adwcc.update, consensus.update)
