"""Controllers: a vehicle's mission after planning (docs/plugins.md "Controller").

A :class:`Controller` turns the plan into autopilot primitives: ``mission(ctx)`` is a
generator procedure (:mod:`.primitives`: ``Turn``, ``Snap``, ``Sweep``, ``Move``, ``Wait``)
driven by the machine from the plan to the end, returning "arrived" or "gave_up".  It reads
only :class:`.motion.MotionContext` (the plan, the scenario, the compass, the dead-reckoned
position) and the answers to its requests (camera frames, autopilot reports, sim time).
``strategy.controller`` names it (:mod:`shoal.plugins`); the built-ins are

* ``hybrid`` (:class:`Hybrid`, the paper's Strategy 1): transit, then (detour and) ADWCC
  if hampered, and with ``strategy.settle = "adwcc"`` ADWCC loops once the others should
  have arrived (:mod:`.motion` has the readings);
* ``consensus`` (:class:`Consensus`, the baseline): consensus loops from the start; with
  ``strategy.consensus_stop = "formation"`` a stop is held and re-checked (:func:`hold`).

:class:`.loopctl.LoopController` is the short way to write one: the loop (scan, measure,
move, escape, hold) is done for it and it decides only the step from a
:class:`.loopctl.Sighting` - the inputs ADWCC gets: relative sightings by ord, the plan's
expected vectors, obstacle vectors.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Protocol, runtime_checkable

import numpy as np

from shoal import plugins, policy
from shoal.ids import vehicle_ids
from shoal.scenario import eps_tr

from .closedloop import LegFix
from .detour import detour
from .estimate import inliers
from .legclock import SETTLE_QUORUM, heard_wait, near_legs
from .loop import control_loop
from .motion import (
    OUTLIER_FLOOR,
    RECHECK_S,
    RESUME_EPS,
    MotionContext,
    Proc,
    _measure,
    loop_scan,
    transit,
)
from .primitives import Request, Wait


@runtime_checkable
class Controller(Protocol):
    """``mission(ctx) -> Generator[Request, object, str]`` (module doc, docs/plugins.md)."""

    def mission(self, ctx: MotionContext) -> Proc: ...


def mission(ctx: MotionContext) -> Proc:
    """The mission of the scenario's controller (built-in or plugin, :mod:`shoal.plugins`)."""
    return plugins.resolve(ctx.sc).controller.mission(ctx)


def hold(ctx: MotionContext) -> Generator[Request, object, None]:
    """A stopped consensus vehicle (``consensus_stop = "formation"``, :mod:`.motion` doc):
    arrived, it scans every ``RECHECK_S`` and returns (to loop again) once the undamped
    estimate of the same update its loop uses is off by more than ``RESUME_EPS`` x eps_tr."""
    sc, me = ctx.sc, ctx.me
    ctx.set_phase("arrived")
    expected, own_ord = ctx.plan.expected(me), ctx.plan.ord_of[me]
    valid = {int(v) for v in vehicle_ids(sc.swarm.count)}
    eps = eps_tr(sc)
    while True:
        yield Wait(RECHECK_S)
        s = yield from loop_scan(ctx, valid, expected, np.zeros(2))
        seen = _measure(ctx, s)
        if policy.of(sc).reject_outliers:
            seen = inliers(seen, expected, OUTLIER_FLOOR * sc.pattern.d_e)
        if not seen:
            ctx.log.append("re-check: nobody of the plan in view, hold")
            continue
        u = ctx.algo.consensus(own_ord, seen, expected, np.zeros((0, 2)), None,
                               r=sc.vehicle.length_m, eps_tr=eps, stop_rule=policy.of(sc).stop)
        err = float(np.hypot(*u.error))
        ctx.log.append(f"re-check: err {err:.3f} sees {list(u.neighbours)}")
        if err > RESUME_EPS * eps:
            ctx.log.append(f"re-check: err {err:.3f} sees {list(u.neighbours)}: loop again")
            return


def transit_all_s(ctx: MotionContext) -> float:
    """When the members the settle loop will look at (slots within camera range of mine)
    should have ended their legs, in s after the plan: their longest leg at ``SETTLE_SPEED``
    of full speed plus a half turn and a margin, waits and side steps of the plan's schedule
    included (:func:`.legclock.near_legs`, my own leg among them)."""
    return max(near_legs(ctx, with_me=True).values())


def settle_wait(ctx: MotionContext, t0: float) -> Generator[Request, object, None]:
    """Wait until the members near my slot should have ended their legs (plan at ``t0``):
    by the own plan (``strategy.settle_wait = "own"``), or by theirs as heard
    (``"heard"``, :mod:`.legclock`; at most ``lost_after_s`` past the own bound)."""
    pol = policy.of(ctx.sc)
    if pol.settle_heard and ctx.peers is not None:
        cap = t0 + transit_all_s(ctx) + ctx.sc.strategy.lost_after_s
        yield from heard_wait(ctx, t0, cap, SETTLE_QUORUM if pol.settle_done else None)
        return
    now, end = (yield Wait(0.0)), t0 + transit_all_s(ctx)
    if end > now:
        yield Wait(end - now)


class Hybrid:
    """``strategy.controller = "hybrid"``: the paper's Strategy 1 (module doc)."""

    def __init__(self, sc=None):
        pass

    def mission(self, ctx: MotionContext) -> Proc:
        pol = policy.of(ctx.sc)
        t0 = yield Wait(0.0)
        fix = ctx.fix = LegFix(ctx) if pol.closed_transit else None
        out = yield from transit(ctx)
        ctx.fix = None
        if out == "arrived":
            if fix is not None:
                yield from fix.finish()
            if not pol.settle:
                return out
            ctx.set_phase("adwcc")
            yield from settle_wait(ctx, t0)
            return (yield from control_loop(ctx, "adwcc"))
        if pol.detour:
            yield from detour(ctx)
            ctx.set_phase("adwcc")
        if ctx.member_stops and pol.settle:
            # stopped by a member's hull, most likely still on its leg: loop once the legs
            # near are over, as an unhampered vehicle does (a loop among moving neighbours
            # stops on where they were)
            yield from settle_wait(ctx, t0)
        return (yield from control_loop(ctx, "adwcc"))


class Consensus:
    """``strategy.controller = "consensus"``: the baseline's loops from the start; with
    ``consensus_stop = "formation"`` a stop is held and re-checked (:func:`hold`)."""

    def __init__(self, sc=None):
        pass

    def mission(self, ctx: MotionContext) -> Proc:
        while True:
            out = yield from control_loop(ctx, "consensus")
            if out != "arrived" or not policy.of(ctx.sc).formation_stop:
                return out
            yield from hold(ctx)


__all__ = ["Consensus", "Controller", "Hybrid", "hold", "mission", "settle_wait",
           "transit_all_s"]
