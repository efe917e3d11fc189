"""Slot assignment: TOLC (the paper's), TOLC + uncrossing, and three exact baselines.

``plan(ids, points, pattern, method)`` places the pattern by eq. 5 (:func:`shoal.tolc.pattern_pose`;
the pattern's slot centroid sits on the centroid of the points, its +y axis on the principal
eigenvector), assigns every vehicle a slot and returns each vehicle's straight leg
``(d, eta)`` (Alg. 1 line 13), the number of crossing leg pairs, the total and the longest leg.

Methods (docs/design.md §5):

* ``tolc`` — Alg. 1 lines 9-12 with Remark 2 (:func:`shoal.tolc.tolc_assign`), O(n log n);
* ``tolc-uncross`` — ``tolc`` then "while two legs cross, swap their goals"
  (:mod:`shoal.uncross`): zero crossings, total never longer;
* ``hungarian`` — minimum total distance (``scipy.optimize.linear_sum_assignment``);
* ``capt`` — minimum total squared distance, as in CAPT (Turpin et al. 2014);
* ``bottleneck`` — minimum longest leg (binary search over the sorted distances with a
  bipartite perfect-matching test), then minimum total among those.

Determinism: everything is computed on the vehicles sorted by id, in the pattern frame, on
costs snapped to ``REL_TOL`` of the set's size, so the result depends only on the geometry
(and on ids for exact ties): the same vehicle gets the same slot whatever the listing order
and after any translation + rotation of all points (the slots move with them).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Protocol, runtime_checkable

import numpy as np

from .geometry import count_crossings
from .ids import VehicleId
from .pattern import Pattern
from .tolc import (
    REL_TOL,
    from_pattern_frame,
    pattern_pose,
    snap,
    to_pattern_frame,
    tolc_assign,
)
from .uncross import uncross

METHODS = ("tolc", "tolc-uncross", "hungarian", "capt", "bottleneck")
#: the exact methods build an n x n cost matrix; beyond this they are refused (memory, time)
EXACT_MAX = 6000


@runtime_checkable
class Assigner(Protocol):
    """Who takes which slot (docs/plugins.md "Assigner").

    ``assign(starts, slots, keys) -> perm``: ``starts`` (n, 2) the vehicles' positions and
    ``slots`` (n, 2) the slots, both in the pattern frame (m; +y toward the apex, slot
    centroid on the vehicles' centroid, eq. 5), vehicles sorted by id, ``keys`` (n,) their
    ids; ``perm[i]`` is the slot row (ord) of vehicle ``i``: a permutation of ``0..n-1``.
    Deterministic: a function of its inputs alone (no clock, no global RNG); it must not
    modify its inputs.  Built in: ``tolc``, ``tolc-uncross``, ``hungarian``, ``capt``,
    ``bottleneck`` (:class:`BuiltinAssigner`)."""

    def assign(self, starts: np.ndarray, slots: np.ndarray, keys: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class BuiltinAssigner:
    """One of :data:`METHODS` as an :class:`Assigner` (the module doc describes them)."""

    name: str

    def assign(self, starts: np.ndarray, slots: np.ndarray, keys: np.ndarray) -> np.ndarray:
        return _assign(self.name, starts, slots, keys)


def tolc(sc=None) -> Assigner:
    """Factory of the built-in ``tolc`` (the scenario is not needed)."""
    return BuiltinAssigner("tolc")


def tolc_uncross(sc=None) -> Assigner:
    return BuiltinAssigner("tolc-uncross")


def hungarian(sc=None) -> Assigner:
    return BuiltinAssigner("hungarian")


def capt(sc=None) -> Assigner:
    return BuiltinAssigner("capt")


def bottleneck(sc=None) -> Assigner:
    return BuiltinAssigner("bottleneck")


@dataclass(frozen=True, eq=False)
class Plan:
    """Who goes where: slots in the INPUT frame (row = ord), each vehicle's straight leg."""

    ids: tuple[VehicleId, ...]
    ord_of: Mapping[VehicleId, int]
    slots: np.ndarray
    parent: tuple[int | None, ...]
    origin: np.ndarray
    axis_deg: float
    legs: Mapping[VehicleId, tuple[float, float]]
    crossings: int          # crossing leg pairs (shoal.geometry); -1 if not counted
    total: float
    longest: float
    method: str = "tolc"
    id_of_ord: tuple[VehicleId, ...] = ()

    def slot_of(self, vid: VehicleId) -> np.ndarray:
        """The slot position (input frame) of vehicle ``vid``."""
        return self.slots[self.ord_of[vid]]

    def parent_id(self, vid: VehicleId) -> VehicleId | None:
        """The vehicle holding the parent slot of ``vid``'s slot (None for the leader)."""
        p = self.parent[self.ord_of[vid]]
        return None if p is None else self.id_of_ord[p]


def _validate(ids: Sequence[VehicleId], points: np.ndarray, method: str | None) -> np.ndarray:
    if method is not None and method not in METHODS:
        raise ValueError(f"unknown assignment method {method!r}; known: {', '.join(METHODS)}")
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {p.shape}")
    if len(p) == 0:
        raise ValueError("no vehicles: need at least one position")
    if len(ids) != len(p):
        raise ValueError(f"{len(ids)} ids but {len(p)} positions")
    bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
    if len(bad):
        raise ValueError(f"non-finite position for id {ids[int(bad[0])]}")
    seen: set[int] = set()
    for v in ids:
        if int(v) in seen:
            raise ValueError(f"duplicate id {v}")
        seen.add(int(v))
    if method in ("hungarian", "capt", "bottleneck") and len(p) > EXACT_MAX:
        raise ValueError(f"{method} needs an n x n cost matrix: n={len(p)} exceeds {EXACT_MAX}")
    return p


def bottleneck_assign(cost: np.ndarray) -> np.ndarray:
    """Minimise the largest ``cost`` of the assignment, then the sum among those.

    Search over the sorted edge costs — exponential from the trivial lower bound (every row
    and column needs an edge), then binary — with a perfect-matching feasibility test on the
    admissible edges (Hopcroft-Karp, scipy); then the minimum-sum perfect matching on those
    edges (LAPJV, the others forbidden)."""
    from scipy.optimize import linear_sum_assignment
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    n = len(cost)
    flat = cost.ravel()
    order = np.argsort(flat, kind="stable")
    values = flat[order]
    floor = max(cost.min(axis=1).max(), cost.min(axis=0).max())

    def edges(k):                      # all edges no costlier than the k-th cheapest
        m = int(np.searchsorted(values, values[k], side="right"))
        idx = order[:m]
        return csr_matrix((np.ones(m, dtype=bool), (idx // n, idx % n)), shape=(n, n))

    def feasible(k):
        return bool(np.all(maximum_bipartite_matching(edges(k), perm_type="column") >= 0))

    lo = int(np.searchsorted(values, floor))
    step, hi = n, lo
    while not feasible(hi):
        lo, hi = hi + 1, min(hi + step, len(values) - 1)
        step *= 2
    while lo < hi:
        mid = (lo + hi) // 2
        if feasible(mid):
            hi = mid
        else:
            lo = mid + 1
    # minimum sum on the admissible edges: dense LAPJV with the rest forbidden is much faster
    # here than scipy's sparse variant on these near-critical graphs
    rows, cols = linear_sum_assignment(np.where(cost <= values[lo], cost, np.inf))
    perm = np.empty(n, dtype=np.int64)
    perm[rows] = cols
    return perm


def _assign(method: str, p: np.ndarray, f: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """perm[i] = ord of (sorted) vehicle i; p, f in the pattern frame."""
    if len(p) == 1:
        return np.zeros(1, dtype=np.int64)
    if method in ("tolc", "tolc-uncross"):
        perm = tolc_assign(p, f, keys)
        return uncross(p, f, perm)[0] if method == "tolc-uncross" else perm
    from scipy.spatial.distance import cdist  # scipy only off TOLC (a vehicle's memory)

    scale = max(float(np.sqrt(np.mean(p**2))), float(np.sqrt(np.mean(f**2))), 1e-12)
    tol = REL_TOL * scale
    dist = snap(cdist(p, f), tol)                  # integers on the tol grid: exact ties
    if method == "capt":
        cost = snap(cdist(p, f, "sqeuclidean"), tol * scale)
    elif method == "hungarian":
        cost = dist
    else:
        return bottleneck_assign(dist)
    from scipy.optimize import linear_sum_assignment

    rows, cols = linear_sum_assignment(cost)
    perm = np.empty(len(p), dtype=np.int64)
    perm[rows] = cols
    return perm


def _heading_deg(v: np.ndarray) -> np.ndarray:
    """Compass heading of each row vector (deg, 0 = +x, CCW) in [0, 360); 0 for a zero vector."""
    deg = np.degrees(np.arctan2(v[:, 1], v[:, 0])) % 360.0
    return np.where(np.hypot(v[:, 0], v[:, 1]) > 0, deg, 0.0)


def longest_leg_floor(ids: Sequence[VehicleId], points: np.ndarray, pattern: Pattern) -> float:
    """A lower bound on the longest leg of ANY assignment, in O(n log n) (k-d trees).

    Every vehicle must reach some slot and every slot must be reached, so no assignment's
    longest leg is below ``max(max_i min_o d(i, o), max_o min_i d(i, o))`` — the same bound
    ``bottleneck`` starts its search from, and usually (8-9 runs in 10 measured) its optimum.
    For ``t_lb`` at sizes where the exact ``bottleneck`` is refused (n > EXACT_MAX)."""
    p = _validate(ids, points, "tolc")
    order = np.argsort(np.asarray([int(v) for v in ids], dtype=np.int64), kind="stable")
    ps = p[order]
    origin, axis = pattern_pose(ps, keys=np.asarray([int(ids[k]) for k in order]))
    xy = pattern.slots(len(p)).xy
    slots = from_pattern_frame(xy - xy.mean(axis=0), origin, axis)
    from scipy.spatial import cKDTree

    return float(max(cKDTree(slots).query(p)[0].max(), cKDTree(p).query(slots)[0].max()))


def plan(ids: Sequence[VehicleId], points: np.ndarray, pattern: Pattern,
         method: str | Assigner = "tolc", *, crossings: bool = True,
         offset: tuple[float, float] = (0.0, 0.0), turn_deg: float = 0.0) -> Plan:
    """Place ``pattern`` on ``points`` (eq. 5) and assign slots by ``method`` (module doc).

    ``crossings=False`` skips the exact crossing count (``Plan.crossings`` is then -1): with
    TOLC's long legs it costs more than the assignment itself at 10^5 vehicles.
    ``offset`` (pattern frame, m; a deviation for dead hulls, :mod:`shoal.clearing`) moves
    the slots' centroid off the points' centroid; the assignment is made to the moved slots.
    ``turn_deg`` turns the pattern frame from eq. 5's axis (counter-clockwise, about the
    centroid; a deviation for known rocks, :mod:`shoal.vehicle.posing`); ``offset`` is then
    in the turned frame.  0 is eq. 5, bit for bit.
    ``method``: a built-in name (:data:`METHODS`) or an :class:`Assigner` (a plugin,
    :mod:`shoal.plugins`, whose answer that module checks).
    """
    builtin = isinstance(method, str)
    p = _validate(ids, points, method if builtin else None)
    off = np.asarray(offset, dtype=float).reshape(2)
    if not np.isfinite(off).all():
        raise ValueError(f"offset must be finite, got {offset}")
    ids = tuple(VehicleId(int(v)) for v in ids)
    n = len(p)
    order = np.argsort(np.asarray(ids, dtype=np.int64), kind="stable")
    sorted_ids = np.asarray(ids, dtype=np.int64)[order]
    ps = p[order]
    origin, axis = pattern_pose(ps, keys=sorted_ids)
    if turn_deg:
        axis = axis + math.radians(float(turn_deg))
    slots = pattern.slots(n)
    f = slots.xy - slots.xy.mean(axis=0) + off     # slot centroid on the points' centroid
    ppf = to_pattern_frame(ps, origin, axis)
    perm_sorted = _assign(method, ppf, f, sorted_ids) if builtin or len(p) == 1 \
        else method.assign(ppf, f, sorted_ids)
    perm = np.empty(n, dtype=np.int64)
    perm[order] = perm_sorted
    slots_in = from_pattern_frame(f, origin, axis)
    slots_in.setflags(write=False)
    vec = slots_in[perm] - p
    d = np.hypot(vec[:, 0], vec[:, 1])
    eta = _heading_deg(vec)
    id_of_ord = [VehicleId(0)] * n
    for v, o in zip(ids, perm.tolist(), strict=True):
        id_of_ord[o] = v
    origin = np.array(origin, dtype=float)
    origin.setflags(write=False)
    return Plan(
        ids=ids,
        ord_of=MappingProxyType(dict(zip(ids, perm.tolist(), strict=True))),
        slots=slots_in,
        parent=slots.parent,
        origin=origin,
        axis_deg=math.degrees(axis) % 360.0,
        legs=MappingProxyType({v: (float(a), float(b))
                               for v, a, b in zip(ids, d, eta, strict=True)}),
        crossings=count_crossings(ppf, f[perm_sorted]) if crossings else -1,
        total=float(d.sum()),
        longest=float(d.max()),
        method=method if builtin else str(getattr(method, "name", type(method).__name__)),
        id_of_ord=tuple(id_of_ord),
    )
