"""Planning from an agreed set of tables (Alg. 1 lines 5-13): common frame, TOLC, own leg, EPR.

Every member runs :func:`make_plan` on the same tables, roster and scenario, so every member
computes the same plan (the functions are deterministic).  The common frame is the
least-squares solution over the members' tables (:func:`shoal.frame.solve`, robust mode,
anchored at the lowest member).  If the perception graph splits the members, the plan
covers the largest component (ties: the one holding the lowest id); members outside it are
*unplaced* (they hold no slot this epoch and say so) - a deterministic rule every member
applies identically.

The algorithms are passed in as an :class:`Algorithms` bundle so the machine does not fix
which implementation it runs; :func:`default_algorithms` binds the project's modules.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from shoal.scenario import Scenario

from .acoustic import Entry, Epoch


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


def make_plan(tables: Mapping[int, Sequence[Entry]], roster: Sequence[int], epoch: Epoch,
              digest: int, sc: Scenario, algo: Algorithms) -> EpochPlan:
    roster = sorted(int(v) for v in roster)
    tabs = {v: [(int(j), float(x), float(y)) for j, x, y in tables[v]] for v in roster}
    sol = _component(algo, tabs, roster)
    members = tuple(v for v in roster if v in sol.positions)
    unplaced = tuple(v for v in roster if v not in sol.positions)
    pts = np.array([sol.positions[v] for v in members], dtype=float).reshape(-1, 2)
    pat = algo.make_pattern(sc.pattern.kind, sc.pattern.d_e, sc.pattern.phi_e_deg)
    p = algo.plan(list(members), pts, pat, sc.strategy.assignment)
    slot = {v: tuple(float(c) for c in p.slot_of(v)) for v in members}
    return EpochPlan(
        epoch=epoch, digest=digest, members=members, unplaced=unplaced,
        positions={v: tuple(sol.positions[v]) for v in members},
        ord_of={v: int(p.ord_of[v]) for v in members}, slot=slot,
        parent={v: p.parent_id(v) for v in members}, axis_deg=float(p.axis_deg),
        legs={v: (float(p.legs[v][0]), float(p.legs[v][1])) for v in members})
