"""What an ADWCC / consensus loop believes between loops: the no-progress detector, the
running estimates of the way to the slot, the outlier filter and the free goal by a rock.

Pure numpy helpers of :mod:`.motion` (see its module doc for the behaviours they serve).
"""

from __future__ import annotations

import math

import numpy as np

from .primitives import MoveResult, heading_of, unit

STUCK_LOOPS = 3
STUCK_GAIN = 0.9
FIX_LOOPS = 4


class Progress:
    """No-progress detection over the loops of one ADWCC run."""

    def __init__(self, flip_min: float = 0.0):
        self.flip_min = flip_min
        self.best = math.inf
        self.since_best = 0
        self.short_moves = 0
        self.flips = 0
        self.last_step: np.ndarray | None = None

    def observe(self, err: float, step: np.ndarray, plateau_counts: bool,
                obstacle_near: bool = True) -> bool:
        """Stuck?  Two short moves; or, with an obstacle near, two flips of the step's
        direction (in open water a flip is noise, and following a boundary cannot help);
        or, when ``plateau_counts``, ``STUCK_LOOPS`` loops without a new best error."""
        if err < STUCK_GAIN * self.best:
            self.best, self.since_best = err, 0
        else:
            self.since_best += 1
        big = float(np.hypot(*step)) > self.flip_min
        if big and self.last_step is not None and float(
                np.dot(unit(heading_of(step)), unit(heading_of(self.last_step)))) < -0.7:
            self.flips += 1
        elif big:
            self.flips = 0
        if big:
            self.last_step = step
        return (self.short_moves >= 2 or (obstacle_near and self.flips >= 2)
                or (plateau_counts and self.since_best >= STUCK_LOOPS))

    def moved(self, res: MoveResult, commanded: float) -> None:
        short = res.state != "done" or res.hampered
        self.short_moves = self.short_moves + 1 if short and res.travelled_m < 0.5 * commanded \
            else 0

    def reset(self) -> None:
        self.__init__(self.flip_min)


class Fixes:
    """The last ``FIX_LOOPS`` estimates of the way to the slot, each moved along with the
    vehicle since (odometry), for the ``stop_rule = "mean"`` test: one loop's estimate
    carries the image noise of a few sightings, the mean of k has 1/sqrt(k) of it."""

    def __init__(self):
        self.v: list[np.ndarray] = []

    def add(self, est: np.ndarray) -> float | None:
        """Record an estimate; the length of the mean of the last k >= 2 (else None)."""
        self.v = [*self.v[-(FIX_LOOPS - 1):], np.asarray(est, dtype=float)]
        return float(np.hypot(*np.mean(self.v, axis=0))) if len(self.v) >= 2 else None

    def moved(self, d: np.ndarray, keep_below: float) -> None:
        """Carry the estimates along a move; a move longer than ``keep_below`` was made on
        the strength of the estimates themselves (an undamped far step lands where they
        point), so they would vouch for themselves afterwards: drop them."""
        d = np.asarray(d, dtype=float)
        self.v = [e - d for e in self.v] if float(np.hypot(*d)) <= keep_below else []

    def clear(self) -> None:
        self.v = []


def inliers(measured: dict, expected: dict, floor: float) -> dict:
    """Drop the neighbours whose ``e_ij = d_ij - d*_ij`` is far from the others' median
    (``strategy.outliers = "reject"``): a neighbour still on its way (a detour) or a misread
    id is not where the plan expects it, and one of them would drag the weighted mean of
    eq. 6.  Far = beyond ``max(floor, 3 x 1.4826 MAD)`` of the coordinate-wise median; with
    fewer than 3 neighbours nothing is dropped (no majority)."""
    keys = [k for k in measured if k in expected]
    if len(keys) < 3:
        return measured
    e = np.asarray([measured[k] for k in keys], dtype=float) - \
        np.asarray([expected[k] for k in keys], dtype=float)
    dev = np.hypot(*(e - np.median(e, axis=0)).T)
    keep = dev <= max(floor, 3 * 1.4826 * float(np.median(dev)))
    return {k: measured[k] for k, ok in zip(keys, keep, strict=True) if ok}


def blocked_slot(obst: np.ndarray, est: np.ndarray, r: float) -> bool:
    """The estimated slot (``est`` from here) lies within ``2 r`` of an obstacle point."""
    return bool(len(obst)) and float(np.min(np.hypot(*(obst - est).T))) < 2 * r


def free_goal(points, est: np.ndarray, standoff: float) -> np.ndarray:
    """How far the straight way to ``est`` stays ``standoff`` clear of every obstacle point:
    the last such point of the segment (``est`` itself if the whole way is clear, here if
    none is) — the best reachable spot when the slot is on or next to a rock (vectorised
    over 65 samples of the segment)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    est = np.asarray(est, dtype=float)
    if not len(p):
        return est
    cand = np.linspace(0.0, 1.0, 65)[:, None] * est
    gap = np.min(np.hypot(cand[:, None, 0] - p[None, :, 0], cand[:, None, 1] - p[None, :, 1]),
                 axis=1)
    bad = np.flatnonzero(gap < min(standoff, 0.999 * gap[0]))  # already closer: no nearer
    if not len(bad):
        return est
    return cand[bad[0] - 1] if bad[0] > 0 else np.zeros(2)
