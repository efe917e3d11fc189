"""The 360-degree scan (Alg. 1 lines 1-3, Alg. 2 lines 4-6) and the neighbour table.

A scan turns through 24 headings 15 degrees apart - starting at the multiple of 15 nearest
the current heading, counter-clockwise - and takes one camera frame at each.  A dropped
frame (``ok`` false) is retried up to ``retries`` times; a heading whose frames all fail is
skipped and counted.  Detections of the same neighbour in several frames (the 60-degree
field of view overlaps four 15-degree steps) are merged into their mean: the neighbour
table ``{j: p_ij}`` in the compass-aligned frame, as the paper's ``{p_ij}``.

A *sector scan* (``strategy.loop_scan = "sector"``, ADWCC loops only) takes frames at the
headings of :func:`sector_headings` instead: the fewest that cover given bearings.

A *sweep* (``strategy.scan_motion = "sweep"``, loop scans; a deviation from the paper's
stop-and-shoot) turns through the headings without stopping and takes a frame whenever the
previous one is back (every ``frame_interval_s``, ~6 deg apart at 30 deg/s): no turn /
report / frame round trip per heading, which costs a reaction lag each in a real run.  A
full sweep turns 345 deg counter-clockwise in three legs of 115 deg.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Generator
from dataclasses import dataclass, field

import numpy as np

from shoal import wire

from .primitives import Request, Snap, Sweep, Turn

STEP_DEG = 15.0
FRAMES = 24
SECTOR_MARGIN_DEG = 10.0  # a sector frame aims a target this far inside the field of view


@dataclass(frozen=True)
class ScanResult:
    neighbours: dict[int, tuple[float, float]]
    sightings: dict[int, int]
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    frames_ok: int = 0
    headings_missed: int = 0
    retries: int = 0

    def entries(self) -> list[tuple[int, float, float]]:
        return [(j, x, y) for j, (x, y) in sorted(self.neighbours.items())]


def headings(current_deg: float, step: float = STEP_DEG, count: int = FRAMES) -> list[float]:
    k0 = round((current_deg % 360.0) / step)
    return [((k0 + k) * step) % 360.0 for k in range(count)]


def merge(frames: list[wire.CameraFrame], me: int, valid: Collection[int]) -> ScanResult:
    """Mean position per neighbour id over the frames; obstacle points stacked (vectorised)."""
    dets = [(d.id, d.x, d.y) for f in frames for d in f.neighbours if d.id != me and d.id in valid]
    obst = [p for f in frames for p in f.obstacles]
    obstacles = np.asarray(obst, dtype=float).reshape(-1, 2)
    if not dets:
        return ScanResult({}, {}, obstacles, len(frames))
    a = np.asarray(dets, dtype=float)
    ids, inv, counts = np.unique(a[:, 0].astype(int), return_inverse=True, return_counts=True)
    sx = np.bincount(inv, weights=a[:, 1]) / counts
    sy = np.bincount(inv, weights=a[:, 2]) / counts
    nb = {int(i): (float(x), float(y)) for i, x, y in zip(ids, sx, sy, strict=True)}
    return ScanResult(nb, {int(i): int(c) for i, c in zip(ids, counts, strict=True)},
                      obstacles, len(frames))


HULL_RING = 8  # points on the outline of a seen hull (frame_points)


def hull_outline(centres, radius: float) -> np.ndarray:
    """``HULL_RING`` points on a circle of ``radius`` round each hull centre (M, 2): a hull
    seen by its detection (its heading is unknown) as the obstacle points of a rock."""
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    a = np.arange(HULL_RING) * (2 * np.pi / HULL_RING)
    ring = radius * np.column_stack([np.cos(a), np.sin(a)])
    return (c[:, None, :] + ring[None]).reshape(-1, 2)


def frame_points(frame: wire.CameraFrame, me: int, radius: float,
                 skip: Collection[int] = ()) -> np.ndarray:
    """A frame's obstacle points plus the outline of every hull detected in it (but ``me``
    and the ids in ``skip``): what a moving vehicle must not run into (a deviation: the
    paper's transit watches obstacles only, and has no dead hulls)."""
    obst = np.asarray(frame.obstacles, dtype=float).reshape(-1, 2)
    hulls = [(d.x, d.y) for d in frame.neighbours if d.id != me and d.id not in skip]
    return np.vstack([obst, hull_outline(hulls, radius)]) if hulls else obst


def sector_headings(bearings_deg, hfov_deg: float, current_deg: float,
                    margin_deg: float = SECTOR_MARGIN_DEG) -> list[float]:
    """The fewest headings whose field of view (``hfov - 2 margin``) covers every bearing,
    in the order of one sweep from the current heading (the shorter way round).

    Arc cover of points on a circle: greedy from each bearing as the first arc's right
    (clockwise) edge, keep the smallest cover (optimal for the start that is a true edge).
    """
    b = np.sort(np.asarray(bearings_deg, dtype=float).reshape(-1) % 360.0)
    if not len(b):
        return []
    w = max(1.0, hfov_deg - 2 * margin_deg)
    best: list[float] | None = None
    for s in range(len(b)):
        rel = np.sort((b - b[s]) % 360.0)
        cover, k = [], 0
        while k < len(rel):
            cover.append(rel[k] + w / 2)
            k = int(np.searchsorted(rel, rel[k] + w, side="right"))
        if best is None or len(cover) < len(best):
            best = [(c + b[s]) % 360.0 for c in cover]
    return sweep_order(best, current_deg)


def _ang(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def sweep_order(heads: list[float], current_deg: float) -> list[float]:
    """Order headings for the least turning: one sweep across all of them, skipping one of
    the gaps between neighbouring headings and starting at whichever end is cheaper to reach
    from the current heading; every gap and both directions are tried (O(k^2), k small).
    Tested against brute force over all orders."""
    h = sorted(x % 360.0 for x in heads)
    if len(h) <= 1:
        return h
    best, best_cost = h, math.inf
    for k in range(len(h)):
        arc = h[k + 1:] + h[:k + 1]  # counter-clockwise, skipping the gap after h[k]
        span = (arc[-1] - arc[0]) % 360.0
        for seq in (arc, arc[::-1]):
            cost = _ang(current_deg, seq[0]) + span
            if cost < best_cost - 1e-12:
                best, best_cost = seq, cost
    return best


SWEEP_LEG_DEG = 115.0  # < 180: each TurnTo of a full sweep goes the intended way round


def sweep_waypoints(current_deg: float, heads: list[float] | None) -> tuple[float, ...]:
    """Headings a sweep turns through: a full turn (345 deg CCW in 115-deg legs) or the
    given headings, in order."""
    if heads is not None:
        return tuple(float(h) % 360.0 for h in heads)
    k0 = round((current_deg % 360.0) / STEP_DEG) * STEP_DEG
    return tuple((k0 + a) % 360.0 for a in (SWEEP_LEG_DEG, 2 * SWEEP_LEG_DEG, 3 * SWEEP_LEG_DEG))


def scan(me: int, valid: Collection[int], current_deg: float, retries: int = 2,
         heads: list[float] | None = None, sweep: bool = False
         ) -> Generator[Request, object, ScanResult]:
    """The scan procedure: yields Turn/Snap (or one Sweep) requests, returns the merged
    :class:`ScanResult`.  ``heads``: the headings to take frames at (default: the 24 of a
    full scan); ``sweep``: frames while turning through them (module doc)."""
    if sweep:
        frames = yield Sweep(sweep_waypoints(current_deg, heads))
        frames = [f for f in (frames or []) if isinstance(f, wire.CameraFrame)]
        good = [f for f in frames if f.ok]
        res = merge(good, me, valid)
        return ScanResult(res.neighbours, res.sightings, res.obstacles, len(good), 0,
                          len(frames) - len(good))
    good: list[wire.CameraFrame] = []
    missed = tries = 0
    for h in (headings(current_deg) if heads is None else heads):
        yield Turn(h)
        for attempt in range(retries + 1):
            frame = yield Snap()
            if isinstance(frame, wire.CameraFrame) and frame.ok:
                good.append(frame)
                break
            tries += attempt < retries
        else:
            missed += 1
    res = merge(good, me, valid)
    return ScanResult(res.neighbours, res.sightings, res.obstacles, len(good), missed, tries)
