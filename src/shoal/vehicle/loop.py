"""The ADWCC loop (Alg. 2, Strategy 1 (2)) and the consensus baseline's loop (docs/design.md
§8): scan -> vectors to the planned neighbours seen -> ``update`` -> stop, or move.

:mod:`.motion` explains every reading and deviation (sector scans, sweeps, outliers, far
steps, blocked slots, the mean stop, no progress, escapes); this module is the loop
itself, cut into its steps: :func:`_sense` (scan and update), :func:`_aim` (the step, and
the stops that need no move), :func:`_verdict` (a blocked slot's stop, or an escape) and
:func:`_move`.  The switches it honours are the scenario's policies (:mod:`shoal.policy`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from shoal import policy
from shoal.ids import vehicle_ids
from shoal.scenario import eps_tr

from .detour import escape
from .estimate import STUCK_GAIN, STUCK_LOOPS, Fixes, Progress, blocked_slot, free_goal, inliers
from .legclock import only_done
from .motion import (
    CORRIDOR_MARGIN_M,
    FAR_EPS,
    OUTLIER_FLOOR,
    MotionContext,
    Proc,
    _measure,
    loop_scan,
    obstacle_vectors,
    with_hulls,
)
from .primitives import Move, MoveResult, heading_of, unit


@dataclass
class _Loop:
    """One run of loops: its constants and what it carries from loop to loop."""

    phase: str
    update: object
    pol: policy.Policies
    expected: dict
    own_ord: int
    valid: set
    eps: float
    d_e: float
    link: float
    r: float
    standoff: float
    clear: float  # the watch's clearance of a loop's moves
    far_steps: bool
    est: np.ndarray | None = None
    e_hat: np.ndarray | None = None
    cut: bool = False  # the last move, aimed at a free goal, was cut short
    prog: Progress = field(default=None)
    fixes: Fixes = field(default_factory=Fixes)
    best: float = math.inf  # the least error of this run of loops (escapes included)
    escapes: int = 0  # escapes since it was last beaten by STUCK_GAIN


#: escapes in a row without a new best error after which ``unreachable = "stop"`` stops
ESCAPE_BUDGET = 6


def _start(ctx: MotionContext, phase: str) -> _Loop:
    sc, me = ctx.sc, ctx.me
    pol = policy.of(sc)
    eps, r = eps_tr(sc), sc.vehicle.length_m
    lp = _Loop(
        phase=phase, update=ctx.algo.adwcc if phase == "adwcc" else ctx.algo.consensus,
        pol=pol, expected=ctx.plan.expected(me), own_ord=ctx.plan.ord_of[me],
        # members are neighbours, the others obstacles
        valid={int(v) for v in vehicle_ids(sc.swarm.count)}, eps=eps, d_e=sc.pattern.d_e,
        link=sc.vehicle.width_m, r=r,
        standoff=0.5 * math.hypot(r, sc.vehicle.width_m) + CORRIDOR_MARGIN_M,
        clear=min(sc.strategy.clearance_m, r),
        # the baseline keeps its own (uniform, nearly undamped) step: no far steps
        far_steps=pol.far_steps and phase == "adwcc", prog=Progress(2 * eps))
    lp.est = ctx.slot - ctx.position()
    return lp


def control_loop(ctx: MotionContext, phase: str) -> Proc:
    """Alg. 2 (``phase`` "adwcc") or the consensus baseline (``phase`` "consensus")."""
    ctx.set_phase(phase)
    lp = _start(ctx, phase)
    while ctx.loops < ctx.sc.strategy.max_loops:
        ctx.loops += 1
        points, obst, u = yield from _sense(ctx, lp)
        step, err, blocked, done = _aim(ctx, lp, u, points, obst)
        if done:
            return done
        if err < STUCK_GAIN * lp.best:
            lp.best, lp.escapes = err, 0
        verdict = _verdict(ctx, lp, step, err, blocked, obst)
        if verdict == "arrived":
            return verdict
        if verdict == "escape" and _unreachable(ctx, lp, err):
            return "arrived"
        if verdict == "escape":
            goal = step / max(np.hypot(*step), 1e-9) * max(err, float(np.hypot(*step)))
            yield from escape(ctx, points, goal)
            lp.prog.reset()
            lp.fixes.clear()
            lp.e_hat, lp.est = None, None
            continue
        yield from _move(ctx, lp, step, blocked)
    ctx.gave_up = True
    ctx.log.append(f"gave up after {ctx.loops} loops")
    return "gave_up"


def _unreachable(ctx: MotionContext, lp: _Loop, err: float) -> bool:
    """``strategy.unreachable = "stop"``: the loop is about to escape for the
    ``ESCAPE_BUDGET``-th time since its error last fell below ``STUCK_GAIN`` x its best.
    Escaping cannot help (the slot lies where the rocks and the parked hulls leave no way
    in); it stops where it is and calls the slot unreachable - as a blocked slot, so
    ``blocked_slot = "replan"`` reports it.  A deviation (Alg. 2 loops until the error is
    below eps_tr); it bounds the loops by progress, where ``max_loops`` bounds them by
    count only (200 loops of ~15 s, longer than a run)."""
    lp.escapes += 1
    if not lp.pol.stop_unreachable or lp.escapes < ESCAPE_BUDGET:
        return False
    ctx.slot_blocked = True
    ctx.log.append(f"loop {ctx.loops}: {lp.escapes} escapes, no nearer than {lp.best:.2f} m: "
                   f"slot unreachable, stop at {err:.2f} m")
    return True


def _sense(ctx: MotionContext, lp: _Loop):
    """One loop's scan, its obstacles (clustered, hulls without a slot included) and the
    update on the planned neighbours seen (outliers left out if the policy says so)."""
    sc = ctx.sc
    s = yield from loop_scan(ctx, lp.valid, lp.expected, lp.est)
    points = with_hulls(ctx, s)
    obst = obstacle_vectors(points, lp.link)
    seen = _measure(ctx, s)
    if lp.pol.settle_done and lp.phase == "adwcc" and ctx.peers is not None:
        seen = only_done(ctx, seen)  # settle_wait = "done" (shoal.vehicle.legclock)
    if lp.pol.reject_outliers:
        seen = inliers(seen, lp.expected, OUTLIER_FLOOR * lp.d_e)
    u = lp.update(lp.own_ord, seen, lp.expected, obst, lp.e_hat, r=lp.r,
                  q=sc.strategy.q, c=sc.strategy.c, eps_tr=lp.eps, stop_rule=lp.pol.stop,
                  beta_mode=lp.pol.beta)
    return points, obst, u


def _aim(ctx: MotionContext, lp: _Loop, u, points, obst):
    """(step, err, blocked, outcome): the step of this loop (dead reckoning with nobody in
    view, the far step, the free goal of a blocked slot), or "arrived" if it stops here."""
    eps, r = lp.eps, lp.r
    step, err = np.asarray(u.step, dtype=float), float(np.hypot(*u.error))
    blocked = False
    if not u.neighbours:  # nobody of the plan in view: dead reckoning towards the slot
        step = ctx.slot - ctx.position()
        err = float(np.hypot(*step))
        lp.est = step
        if err < eps:
            ctx.log.append(f"loop {ctx.loops}: nobody in view, at the dead-reckoned slot")
            return step, err, blocked, "arrived"
    else:
        est = lp.est = np.asarray(u.error, dtype=float)
        blocked = blocked_slot(obst, est, r)
        mean = lp.fixes.add(est) if lp.pol.stop.mean else None
        if u.stop or lp.pol.stop.mean_stop(mean, err, eps):
            ctx.last_error = err if u.stop else mean
            ctx.log.append(f"loop {ctx.loops}: stop, err {err:.3f} mean {mean} "
                           f"sees {list(u.neighbours)}")
            return step, err, blocked, "arrived"
        if lp.far_steps and err > FAR_EPS * eps:  # far: the undamped estimate
            step = est + np.asarray(u.obstacle_push, dtype=float)
        if blocked:  # a rock by the slot (module doc)
            goal = free_goal(points, est, lp.standoff)
            clear = not bool(np.any(goal != est))
            # the slot, not the way to it: the free spot lies by the slot
            blocked = not clear and float(np.hypot(*(goal - est))) < 2 * r + lp.standoff
            if clear or blocked:  # straight to it: the way keeps the standoff, and the
                step = goal  # obstacle term would hold the vehicle off a free slot
    ctx.last_error = err
    ctx.log.append(f"loop {ctx.loops}: sees {list(u.neighbours)} err {err:.3f} "
                   f"step {float(np.hypot(*step)):.3f}" + (" slot blocked" if blocked else ""))
    return step, err, blocked, None


def _verdict(ctx: MotionContext, lp: _Loop, step, err, blocked, obst) -> str | None:
    """"arrived" (a blocked slot: as close as it gets), "escape" (no progress), or None."""
    eps, r, prog = lp.eps, lp.r, lp.prog
    near = bool(len(obst)) and float(np.min(np.hypot(obst[:, 0], obst[:, 1]))) \
        < 2 * ctx.sc.strategy.clearance_m
    stuck = prog.observe(err, step, near and not blocked and err > FAR_EPS * eps, near)
    # the free spot of a blocked slot lies within 2 r + standoff of it: only there can
    # a cut move or no progress mean "the rock by the slot"; farther away it is
    # something in the way (a parked hull the free goal does not know): go round it
    by_slot = err < 2 * r + 2 * lp.standoff
    if blocked and (float(np.hypot(*step)) < eps
                    or by_slot and (prog.since_best >= STUCK_LOOPS or lp.cut)):
        ctx.slot_blocked = True
        ctx.log.append(f"loop {ctx.loops}: stop by the obstacle, slot blocked")
        return "arrived"
    if blocked and not by_slot and (lp.cut or prog.since_best >= STUCK_LOOPS):
        stuck, blocked = True, False
        ctx.log.append(f"loop {ctx.loops}: {err:.2f} m from a blocked slot, no way: escape")
    return "escape" if stuck and not blocked else None


def _move(ctx: MotionContext, lp: _Loop, step, blocked: bool):
    """The loop's move, capped at ``d_e``, watched; the estimates carried along it."""
    n = float(np.hypot(*step))
    if n > lp.d_e:
        step, n = step * (lp.d_e / n), lp.d_e
    if n < 1e-3:
        return
    lp.e_hat = step
    h = heading_of(step)
    res = yield Move(n, h, ctx.watch(h, n, lp.clear))
    if isinstance(res, MoveResult):
        lp.prog.moved(res, n)
        lp.cut = blocked and lp.prog.short_moves >= 1
        lp.fixes.moved(unit(h) * res.travelled_m, FAR_EPS * lp.eps)
        if lp.est is not None:
            lp.est = lp.est - unit(h) * res.travelled_m
