"""Back to the scan spot when an early plan's epoch ends unagreed: ``strategy.early_abandon``.

Under ``strategy.commit = "complete"`` a vehicle plans and moves once it holds every table,
before it knows that the epoch holds (:func:`shoal.vehicle.pace.may_commit`).  If the epoch
then ends before this vehicle saw its agreement (a member declared lost, a joiner, a
conflict: :mod:`shoal.vehicle.coordination`), every member rescans "from where it got to"
- and the early movers got somewhere the agreed gate would never have taken them, since
without the agreement nobody would have moved.  The rescan's perception graph is then not
the one the swarm had, and Assumption 1 (a connected camera graph) may no longer hold:
the shipped reef-dense-21 (seed 21) lost the only edge linking five members to the other
sixteen (12-6, 6.1 m of a 7 m camera range) when vehicle 12 moved 2.7 m on its epoch-0
plan before that epoch was dropped (three members declared lost - as with ``"agreed"``, at
the same time); the next epoch's plan left the five *unplaced* and the run never ended
(docs/performance.md "#16, third round").

``"return"`` (profile ``shoal``): such a vehicle first goes back along the moves it made,
in reverse, to where it scanned (dead-reckoned: its odometry since that scan), then scans.
Every member applies the same rule from its own knowledge (its plan was made before it saw
the agreement, and it has not seen it since), so the next epoch scans from where the
agreed gate would have left the swarm - the last scan's places, whose graph was connected
(the early plan placed its members) - up to the dead reckoning's error.  The way back uses
the moves' hazard watch; a move it stops ends the way back there (the scan then runs where
the vehicle is, as before).  ``"stay"`` (profile ``paper``, and shoal before): rescan where
it is.  Under ``commit = "agreed"`` no plan is made before the agreement, so neither value
changes anything.

:class:`Trail` records where each move of the epoch's mission began (pure: the odometry
comes in); :func:`go_back` is the procedure.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator

import numpy as np

from .primitives import Move, MoveResult, Request, heading_of

#: m: waypoints closer than this to the previous one are skipped (turns in place)
MIN_STEP_M = 0.05


class Trail:
    """The odometry (since the last scan, which is the origin) at the start of every move of
    the current mission, in order."""

    def __init__(self):
        self.points: list[np.ndarray] = []

    def clear(self) -> None:
        self.points.clear()

    def track(self, proc: Generator, odometry: Callable[[], np.ndarray]) -> Generator:
        """``proc`` unchanged (the same requests, results and return value), recording the
        odometry each time it asks for a Move."""
        value = None
        try:
            while True:
                try:
                    req = proc.send(value)
                except StopIteration as stop:
                    return stop.value
                if isinstance(req, Move):
                    self.points.append(np.array(odometry(), dtype=float))
                value = yield req
        finally:
            proc.close()


def way_back(points, here) -> list[np.ndarray]:
    """The waypoints from ``here`` back to the scan spot (the origin): the moves' starts in
    reverse order, then the origin; one closer than ``MIN_STEP_M`` to the previous is left
    out."""
    out, last = [], np.asarray(here, dtype=float)
    for p in [*reversed(points), np.zeros(2)]:
        p = np.asarray(p, dtype=float)
        if math.dist(p, last) >= MIN_STEP_M:
            out.append(p)
            last = p
    return out


def go_back(trail: Trail, odometry: Callable[[], np.ndarray], watch=None
            ) -> Generator[Request, object, int]:
    """Drive the way back (:func:`way_back`), each leg towards the next waypoint from where
    the odometry says the vehicle is; ``watch(heading, distance)`` gives each move's hazard
    watch.  Stops at the first move that does not end ``done``.  Returns the moves made."""
    moves = 0
    for wp in way_back(trail.points, odometry()):
        vec = wp - odometry()
        d = float(np.hypot(*vec))
        if d < MIN_STEP_M:
            continue
        h = heading_of(vec)
        res = yield Move(d, h, watch(h, d) if watch is not None else None)
        moves += 1
        if not (isinstance(res, MoveResult) and res.state == "done" and not res.hampered):
            break
    return moves
