"""Requests a vehicle procedure yields to the machine, and the path-corridor geometry.

Procedures (the scan, the transit, the ADWCC loop, the escape) are generators: they
``yield`` one request and are resumed with its result, so a sequence like "turn, wait for
the autopilot, take a frame, wait for it" reads as straight-line code while the machine
stays sans-IO (it turns a request into ``SendCmd`` actions and waits for the matching
``Sense``).

* ``Turn(h)``     -> the final :class:`shoal.wire.Autopilot` of a ``TurnTo(h)``
* ``Snap()``      -> the :class:`shoal.wire.CameraFrame` of a ``Frame``
* ``Move(d, h, watch)`` -> :class:`MoveResult`; while the ``Go`` runs the machine keeps
  requesting frames and calls ``watch(frame, travelled_m)``; True stops the move.
* ``Sweep(hs)``   -> the list of :class:`shoal.wire.CameraFrame` taken while turning through
  the headings ``hs`` one after the other, a ``Frame`` requested as soon as the previous
  one arrived (frames while turning: no stop at each heading).
* ``Wait(s)``     -> the sim time (float) once ``s`` seconds have passed (``Wait(0)`` is
  answered at once: the procedures' clock, sim time, never a wall clock).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from shoal import wire


@dataclass(frozen=True, slots=True)
class Turn:
    heading_deg: float


@dataclass(frozen=True, slots=True)
class Snap:
    pass


@dataclass(frozen=True, slots=True)
class Move:
    distance_m: float
    heading_deg: float
    watch: Callable[[wire.CameraFrame, float], bool] | None = None


@dataclass(frozen=True, slots=True)
class Sweep:
    headings_deg: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Wait:
    seconds: float


@dataclass(frozen=True, slots=True)
class MoveResult:
    """``state``: the autopilot's final state (done, blocked, stopped) or ``timeout``;
    ``hampered``: the watch stopped the move."""

    state: str
    travelled_m: float
    hampered: bool


Request = Turn | Snap | Move | Sweep | Wait


def heading_of(v) -> float:
    """Compass heading (deg, 0 = +x, CCW) of a vector."""
    return math.degrees(math.atan2(float(v[1]), float(v[0]))) % 360.0


def unit(heading_deg: float) -> np.ndarray:
    a = math.radians(heading_deg)
    return np.array([math.cos(a), math.sin(a)])


def corridor_hits(points, heading_deg: float, length: float, half_width: float) -> np.ndarray:
    """Which relative points (M, 2) lie in the corridor ahead: 0 < along < length and
    |across| < half_width, along ``heading_deg`` (vectorised)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    u = unit(heading_deg)
    along = p @ u
    across = p[:, 0] * u[1] - p[:, 1] * u[0]
    return (along > 0.0) & (along < length) & (np.abs(across) < half_width)


def corridor_blocked(points, heading_deg: float, length: float, half_width: float) -> bool:
    return bool(corridor_hits(points, heading_deg, length, half_width).any())
