"""The short way to write a controller (docs/plugins.md "Controller"): decide steps only.

A :class:`LoopController` subclass implements :meth:`LoopController.decide`, one loop's
step from a :class:`Sighting` (what ADWCC gets: the planned neighbours' measured vectors by
ord, the plan's expected ones, one vector per obstacle seen), and returns a
:class:`Decision`.  The loop around it is shoal's, with the scenario's policies:

* a full scan each loop (``strategy.scan_motion``: sweep or stop-and-frame), its
  neighbours measured by ord, hulls without a slot counted as obstacles
  (:func:`.motion.with_hulls`), ``strategy.outliers = "reject"`` applied
  (:func:`.estimate.inliers`);
* the step capped at ``d_e``, moved with the hamper watch; two hampered moves in a row
  and the vehicle escapes along the obstacle (:func:`.detour.escape`) first;
* the stop: the decision's ``stop``, or - with ``strategy.stop_rule = "mean"`` and an
  ``estimate`` vector in the decision - the mean of the last loops' estimates
  (:class:`.estimate.Fixes`, as the built-in loops);
* nobody of the plan in view: dead reckoning to the slot;
* after a stop it holds (phase "arrived"), re-checks every ``RECHECK_S`` and loops again
  when the decision's ``error`` exceeds ``RESUME_EPS`` x eps_tr (a formation-wide stop,
  as the consensus baseline's); ``strategy.max_loops`` loops and it gives up.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from shoal import policy
from shoal.ids import vehicle_ids
from shoal.scenario import eps_tr

from .detour import escape
from .estimate import Fixes, inliers
from .motion import (
    FAR_EPS,
    OUTLIER_FLOOR,
    RECHECK_S,
    RESUME_EPS,
    MotionContext,
    Proc,
    _measure,
    loop_scan,
    obstacle_vectors,
    with_hulls,
)
from .primitives import Move, MoveResult, Wait, heading_of, unit


@dataclass(frozen=True)
class Sighting:
    """What one loop saw, as ADWCC gets it (compass-aligned frame, metres).

    ``measured``: ord -> ``d_ij = p_j - p_i`` of every planned neighbour seen;
    ``expected``: ord -> ``d*_ij = slot_j - slot_i`` of every other member; ``obstacles``
    (k, 2): one vector per obstacle seen (its nearest point; hulls holding no slot
    included); ``own_ord`` the vehicle's slot; ``loop`` counts from 1."""

    loop: int
    own_ord: int
    measured: Mapping[int, tuple[float, float]]
    expected: Mapping[int, tuple[float, float]]
    obstacles: np.ndarray
    eps_tr: float
    d_e: float
    hull_length: float


@dataclass(frozen=True)
class Decision:
    """A loop's answer: move by ``step`` (m, compass-aligned frame; capped at ``d_e``),
    or ``stop``; ``error`` (m) the estimated distance to the slot (logs, the hold);
    ``estimate`` the estimated vector to the slot (for the "mean" stop; optional)."""

    step: tuple[float, float]
    stop: bool = False
    error: float | None = None
    estimate: tuple[float, float] | None = None


class LoopController:
    """A controller that only decides steps (module doc)."""

    phase = "consensus"

    def __init__(self, sc=None):
        self.sc = sc

    def decide(self, s: Sighting) -> Decision:
        raise NotImplementedError

    # ------------------------------------------------------------------ the loop
    def mission(self, ctx: MotionContext) -> Proc:
        valid = {int(v) for v in vehicle_ids(ctx.sc.swarm.count)}
        expected = ctx.plan.expected(ctx.me)
        while True:
            ctx.set_phase(self.phase)
            out = yield from self._loops(ctx, valid, expected)
            if out != "arrived":
                return out
            ctx.set_phase("arrived")
            yield from self._hold(ctx, valid, expected)

    def _hold(self, ctx: MotionContext, valid, expected) -> Proc:
        """Re-check every ``RECHECK_S``; return once the estimate is off."""
        while True:
            yield Wait(RECHECK_S)
            sight, _ = yield from self._sight(ctx, valid, expected)
            if sight.measured:
                _, d = self._decide(sight)
                if d.error is not None and d.error > RESUME_EPS * sight.eps_tr:
                    ctx.log.append(f"re-check: err {d.error:.3f}: loop again")
                    return

    def _sight(self, ctx: MotionContext, valid, expected):
        s = yield from loop_scan(ctx, valid, expected, None)
        points = with_hulls(ctx, s)
        seen = _measure(ctx, s)
        if policy.of(ctx.sc).reject_outliers:
            seen = inliers(seen, expected, OUTLIER_FLOOR * ctx.sc.pattern.d_e)
        return Sighting(ctx.loops, ctx.plan.ord_of[ctx.me], seen, expected,
                        obstacle_vectors(points, ctx.sc.vehicle.width_m), eps_tr(ctx.sc),
                        ctx.sc.pattern.d_e, ctx.sc.vehicle.length_m), points

    def _decide(self, sight: Sighting) -> tuple[np.ndarray, Decision]:
        d = self.decide(sight)
        if not isinstance(d, Decision):
            raise TypeError(f"decide() returned a {type(d).__name__}, not a Decision")
        step = np.asarray(d.step, dtype=float).reshape(2)
        bad = not np.isfinite(step).all() or (d.error is not None and not np.isfinite(d.error))
        if bad or (d.estimate is not None and not np.isfinite(d.estimate).all()):
            raise ValueError(f"decide() returned a non-finite value: step {step.tolist()}, "
                             f"error {d.error}, estimate {d.estimate}")
        return step, d

    def _stop(self, ctx: MotionContext, d: Decision, fixes: Fixes, eps: float) -> bool:
        rule = policy.of(ctx.sc).stop
        if d.stop:
            return True
        if d.estimate is None or not rule.mean:
            return False
        mean = fixes.add(np.asarray(d.estimate, dtype=float))
        return rule.mean_stop(mean, float(np.hypot(*d.estimate)), eps)

    def _loops(self, ctx: MotionContext, valid, expected) -> Proc:
        sc = ctx.sc
        eps, d_e = eps_tr(sc), sc.pattern.d_e
        fixes, cut = Fixes(), 0
        while ctx.loops < sc.strategy.max_loops:
            ctx.loops += 1
            sight, points = yield from self._sight(ctx, valid, expected)
            if not sight.measured:  # nobody of the plan in view: dead reckoning
                step = ctx.slot - ctx.position()
                if float(np.hypot(*step)) < eps:
                    return "arrived"
            else:
                step, d = self._decide(sight)
                ctx.last_error = d.error
                if self._stop(ctx, d, fixes, eps):
                    ctx.log.append(f"loop {ctx.loops}: stop, err {d.error}")
                    return "arrived"
            n = float(np.hypot(*step))
            if n > d_e:
                step, n = step * (d_e / n), d_e
            if cut >= 2:  # two moves cut short in a row: go round what is in the way
                yield from escape(ctx, points, step)
                fixes.clear()
                cut = 0
                continue
            if n < 1e-3:
                continue
            h = heading_of(step)
            res = yield Move(n, h, ctx.watch(h, n, min(sc.strategy.clearance_m,
                                                       sc.vehicle.length_m)))
            if isinstance(res, MoveResult):
                cut = cut + 1 if res.hampered or res.state == "blocked" else 0
                ctx.hampered |= res.hampered
                fixes.moved(unit(h) * res.travelled_m, FAR_EPS * eps)
        ctx.gave_up = True
        return "gave_up"
