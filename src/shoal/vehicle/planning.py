"""Planning from an agreed set of tables (Alg. 1 lines 5-13): common frame, TOLC, own leg, EPR.

Every member runs :func:`make_plan` on the same tables, roster and scenario, so every member
computes the same plan (the functions are deterministic).  The common frame is the
least-squares solution over the members' tables (:func:`shoal.frame.solve`, robust mode,
anchored at the lowest member).  If the perception graph splits the members, the plan
covers the largest component (ties: the one holding the lowest id); members outside it are
*unplaced* (they hold no slot this epoch and say so) - a deterministic rule every member
applies identically.

Hulls without a slot (a deviation; the paper has no kills).  The tables carry every id a
member saw, and the common frame places the ids outside the roster too: a killed vehicle's
hull, still where it stopped, or a vehicle not (yet) let back in.  TOLC places the pattern
on the members alone, so a slot could lie on such a hull; the plan then translates the
whole pattern by the smallest offset that keeps every slot :func:`hull_clearance` away from
every one of them (:func:`shoal.clearing.clear_offset`, in the pattern frame of eq. 5, so
every member computes the same offset from the same tables whatever their order, and a
rigid motion of the scene moves the plan with it), and assigns the slots where they are
then.  With no such hull within the clearance of a slot the plan is the paper's.

Rocks (a deviation, :mod:`shoal.vehicle.rocks`): the tables also carry the rock points each
scan saw (id 0); the frame solve leaves them out, the plan moves them into the common frame
and keeps the slots ``hull_clearance`` off them in the same translation - unless that
translation is longer than :func:`shoal.vehicle.rocks.max_shift`; then it clears the dead
hulls alone and leaves the rocks to the loops (``EpochPlan.rocks`` is then empty).

The algorithms are passed in as an :class:`Algorithms` bundle so the machine does not fix
which implementation it runs; :func:`default_algorithms` binds the project's modules.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from functools import partial

import numpy as np

from shoal import plugins, policy
from shoal.clearing import clear_offset
from shoal.scenario import Scenario
from shoal.tolc import to_pattern_frame

from . import posing, rocks
from .acoustic import Entry, Epoch

#: a slot's distance to a hull without a slot, beyond the hull-to-hull contact distance and
#: the reach of the ADWCC obstacle term (2 hull lengths): the hull's place in the common
#: frame carries the image noise of a few sightings
HULL_MARGIN_M = 0.5


def hull_clearance(sc: Scenario) -> float:
    """How far every slot stays from a hull that holds no slot (m): the larger of the
    transit clearance and two hull lengths (eq. 6's obstacle reach), plus ``HULL_MARGIN_M``."""
    return max(sc.strategy.clearance_m, 2 * sc.vehicle.length_m) + HULL_MARGIN_M


@dataclass(frozen=True)
class Algorithms:
    solve: Callable  # shoal.frame.solve(tables, robust=, members=) -> FrameSolution
    disconnected: type  # shoal.frame.DisconnectedError
    make_pattern: Callable  # shoal.pattern.make_pattern(kind, d_e, phi_e_deg)
    plan: Callable  # shoal.assign.plan(ids, points, pattern, method) -> Plan
    adwcc: Callable  # shoal.adwcc.update
    consensus: Callable  # shoal.consensus.update


def default_algorithms() -> Algorithms:
    from shoal import adwcc, assign, consensus, frame, pattern

    return Algorithms(frame.solve, frame.DisconnectedError, pattern.make_pattern, assign.plan,
                      adwcc.update, consensus.update)


@dataclass(frozen=True)
class EpochPlan:
    """Everyone's slot (the EPR) in the common frame of one epoch."""

    epoch: Epoch
    digest: int
    members: tuple[int, ...]  # vehicles holding a slot
    unplaced: tuple[int, ...]  # roster members outside the planned component
    positions: Mapping[int, tuple[float, float]]  # common frame, when the tables were taken
    ord_of: Mapping[int, int]
    slot: Mapping[int, tuple[float, float]]
    parent: Mapping[int, int | None]
    axis_deg: float
    legs: Mapping[int, tuple[float, float]]  # vid -> (d, eta_deg)
    hulls: Mapping[int, tuple[float, float]] = field(default_factory=dict)  # no slot, seen
    rocks: tuple[tuple[float, float], ...] = ()  # rock points in the tables, common frame
    offset: tuple[float, float] = (0.0, 0.0)  # pattern frame: the move off hulls and rocks
    #: every rock point in the tables, one per shared cell, common frame (routes.py)
    reef: tuple[tuple[float, float], ...] = ()

    def expected(self, me: int) -> dict[int, tuple[float, float]]:
        """``d*_ij = slot_j - slot_i`` for every other member, keyed by ord_j."""
        sx, sy = self.slot[me]
        return {self.ord_of[j]: (x - sx, y - sy) for j, (x, y) in self.slot.items() if j != me}


def _solve(algo: Algorithms, tables, members: Sequence[int]):
    """Robust least squares; the plain solve if the robust one fails numerically (seen:
    a singular IRLS factor on noise-free tables).  Deterministic, so every member agrees."""
    try:
        return algo.solve(tables, robust=True, members=members)
    except algo.disconnected:
        raise
    except (RuntimeError, ArithmeticError, np.linalg.LinAlgError):
        return algo.solve(tables, robust=False, members=members)


def _component(algo: Algorithms, tables, roster: Sequence[int]):
    try:
        return _solve(algo, tables, roster)
    except algo.disconnected as e:
        comps = [sorted(set(c) & set(roster)) for c in e.components]
        best = max((c for c in comps if c), key=lambda c: (len(c), -c[0]))
        return _solve(algo, tables, best)


#: plans memoised by their whole input (make_plan is a pure function of it)
PLAN_CACHE = 4
_plans: OrderedDict[tuple, EpochPlan] = OrderedDict()


def make_plan(tables: Mapping[int, Sequence[Entry]], roster: Sequence[int], epoch: Epoch,
              digest: int, sc: Scenario, algo: Algorithms) -> EpochPlan:
    """The epoch's plan from the agreed tables (frame, Alg. 1 assignment, hull offset).

    Memoised on the whole input (every table entry, the roster, the epoch, the pattern,
    the assignment method, the hull clearance and the algorithms): in one process - the
    in-process runner - the N members of an epoch plan from the same agreed tables and
    the first one's result serves the others (each gets its own copy), where N vehicles
    would each have solved the same 1 000-node frame.  A vehicle process plans once per
    epoch either way.  docs/scaling.md."""
    try:
        key = (tuple(sorted((int(v), tuple(tuple(e) for e in tables[v])) for v in roster)),
               tuple(epoch), int(digest), sc.pattern, sc.strategy.assignment,
               hull_clearance(sc), sc.strategy.rocks, algo)
        hit = _plans.get(key)  # (hashes the key: a TypeError if unhashable)
    except (TypeError, KeyError):  # unhashable or incomplete input: no memo
        return _make_plan(tables, roster, epoch, digest, sc, algo)
    if hit is None:
        hit = _plans[key] = _make_plan(tables, roster, epoch, digest, sc, algo)
        if len(_plans) > PLAN_CACHE:
            _plans.popitem(last=False)
    return replace(hit, **{f.name: dict(getattr(hit, f.name)) for f in fields(hit)
                           if isinstance(getattr(hit, f.name), dict)})


def _make_plan(tables: Mapping[int, Sequence[Entry]], roster: Sequence[int], epoch: Epoch,
               digest: int, sc: Scenario, algo: Algorithms) -> EpochPlan:
    roster = sorted(int(v) for v in roster)
    parts = {v: rocks.split(tables[v]) for v in roster}
    tabs = {v: seen for v, (seen, _) in parts.items()}
    sol = _component(algo, tabs, roster)
    members = tuple(v for v in roster if v in sol.positions)
    unplaced = tuple(v for v in roster if v not in sol.positions)
    pts = np.array([sol.positions[v] for v in members], dtype=float).reshape(-1, 2)
    pat, method = _algorithms(algo, sc)
    p = algo.plan(list(members), pts, pat, method)
    hulls = {int(v): tuple(float(c) for c in xy) for v, xy in sorted(sol.positions.items())
             if int(v) not in members}
    rock = rocks.common_points({v: parts[v][1] for v in members}, sol.positions)
    reef = tuple((float(x), float(y)) for x, y in rocks.reduce(rock))
    dead = np.array(list(hulls.values()), dtype=float).reshape(-1, 2)
    clearance, shift = hull_clearance(sc), rocks.max_shift(sc.pattern.d_e)
    off, kept = _clear(p, dead, rock, clearance, shift)
    best = None
    if policy.of(sc).around_rocks and posing.needs_pose(p.slots, rock, clearance) \
            and not len(kept):  # no shift clears the rocks: turn the pattern (posing.py)
        best = posing.turned(partial(algo.plan, list(members), pts, pat,
                                     method), dead, rock, clearance, shift)
    if best is not None:
        p, moved, rock = best
        off = moved if moved != (0.0, 0.0) else None
    else:
        rock = kept
        if off is not None:
            p = algo.plan(list(members), pts, pat, method, offset=off)
    slot = {v: tuple(float(c) for c in p.slot_of(v)) for v in members}
    return EpochPlan(
        epoch=epoch, digest=digest, members=members, unplaced=unplaced,
        positions={v: tuple(sol.positions[v]) for v in members},
        ord_of={v: int(p.ord_of[v]) for v in members}, slot=slot,
        parent={v: p.parent_id(v) for v in members}, axis_deg=float(p.axis_deg),
        legs={v: (float(p.legs[v][0]), float(p.legs[v][1])) for v in members},
        hulls=hulls, rocks=tuple((float(x), float(y)) for x, y in rock),
        offset=off or (0.0, 0.0), reef=reef)


def _algorithms(algo: Algorithms, sc: Scenario):
    """(pattern, assignment method) of ``sc``: the bundle's for the built-in pyramid and
    methods (unchanged), the plugins' otherwise (:mod:`shoal.plugins`; their answers are
    checked there and a broken one raises ``PluginError``)."""
    res = plugins.resolve(sc)
    kind, asg = sc.pattern.kind, sc.strategy.assignment
    pat = algo.make_pattern(kind, sc.pattern.d_e, sc.pattern.phi_e_deg) \
        if kind in plugins.BUILTIN["pattern.kind"] else res.pattern
    return pat, asg if asg in plugins.BUILTIN["strategy.assignment"] else res.assigner


def _clear(p, dead: np.ndarray, rock: np.ndarray, clearance: float, shift: float):
    """(pattern-frame move, rock points it clears) of plan ``p``: off the dead hulls and the
    rocks if that move is at most ``shift`` (exact with ``max_norm``, clearing.py), else off
    the dead hulls alone (module doc)."""
    rock = rocks.relevant(rock, p.slots, clearance, shift)
    if len(rock):
        off = _offset(p, np.vstack([dead, rock]), clearance, max_norm=shift)
        if off is None or np.hypot(*off) <= shift:
            return off, rock
    return _offset(p, dead, clearance), np.zeros((0, 2))


def _offset(p, points: np.ndarray, clearance: float, max_norm: float | None = None
            ) -> tuple[float, float] | None:
    """The pattern-frame move of plan ``p`` off ``points`` (hulls without a slot, rock
    points; module doc); None if none.  ``max_norm``: as :func:`clear_offset`'s."""
    if not len(points):
        return None
    axis = np.radians(p.axis_deg)
    s = to_pattern_frame(np.asarray(p.slots, dtype=float), p.origin, axis)
    h = to_pattern_frame(np.asarray(points, dtype=float), p.origin, axis)
    t = clear_offset(s - s.mean(axis=0), h - s.mean(axis=0), clearance, max_norm)
    return (float(t[0]), float(t[1])) if np.any(t != 0.0) else None
