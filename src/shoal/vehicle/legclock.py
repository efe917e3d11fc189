"""When the members near my slot planned and ended their legs: ``strategy.settle_wait``.

With ``settle = "adwcc"`` an unhampered vehicle waits before its ADWCC loops until the
members whose slots are within camera range of its own should have ended their legs (a
loop among neighbours still on their way settles on where they were).  Two readings of
"should have ended" (not a question the paper asks: its Strategy 1 has no settle loop):

* ``"own"`` (profile ``paper``; shoal before #16's second round): the longest of those legs
  at ``SETTLE_SPEED`` of full speed, plus a half turn and a margin, counted from the
  vehicle's *own* plan (:func:`shoal.vehicle.controllers.transit_all_s`).  Right when every
  vehicle plans at about the same time (``strategy.commit = "agreed"``); with
  ``commit = "complete"`` the plans spread over the sharing tail and early vehicles
  settled on neighbours that had not moved yet (swarm-21: 36-76 % distance errors).
* ``"done"``: as ``"heard"``, or over once ``SETTLE_QUORUM`` near members (all, if
  fewer) are heard past their legs; the loops then count only members heard past their
  legs (:func:`only_done`), so an early vehicle settles among those already there and a
  late one settles on them when it comes, instead of everyone near it waiting for it.
* ``"heard"`` (opt-in, with ``commit = "complete"``): the same bound per member, counted from *that member's*
  plan as its heartbeats tell it (a committed heartbeat carries how long ago its sender
  planned, ``acoustic.FLAG_PLAN_AGE``; the estimate ``now - age`` is never before the true
  plan), and over at once for a member heard in phase ``adwcc`` or ``arrived`` (its leg is
  over).  A near member not yet heard planning keeps the wait going, up to
  ``strategy.lost_after_s`` past the own bound (a member that silent is declared lost and
  a new epoch stops everyone anyway).

:class:`LegClock` keeps what the heartbeats said (pure: times come in); :func:`heard_wait`
is the wait procedure.
"""

from __future__ import annotations

import math
from collections.abc import Generator

import numpy as np

from . import acoustic as ac
from . import rightofway
from .motion import SECTOR_RANGE, SETTLE_MARGIN_S, SETTLE_SPEED
from .primitives import Request, Wait

#: heartbeat phases that say "my leg is over" (Hybrid sets "adwcc" before its settle wait)
PAST_TRANSIT = frozenset({"adwcc", "arrived"})
#: s: how often a waiting vehicle looks at what it heard again
POLL_S = 1.0
#: settle_wait = "done": this many near members heard past their legs (or all, if fewer)
#: end the wait
SETTLE_QUORUM = 2


class LegClock:
    """Per roster member of this epoch: the latest time it can have planned (``planned``),
    whether it was heard past its leg (``done``) and arrived (``settled``: its loops are
    over, shoal.vehicle.closedloop).  Cleared by :meth:`begin`."""

    def __init__(self):
        self.planned: dict[int, float] = {}
        self.done: set[int] = set()
        self.settled: set[int] = set()
        self.direct: set[int] = set()  # members any packet was heard from in this epoch

    def begin(self) -> None:
        """A new epoch: nothing heard yet."""
        self.planned.clear()
        self.done.clear()
        self.settled.clear()
        self.direct.clear()

    def heard_from(self, src: int) -> None:
        """Any packet of ``src`` was received (it is in acoustic range)."""
        self.direct.add(src)

    def single_hop(self, roster, me: int) -> bool:
        """Every other member of ``roster`` was heard directly in this epoch."""
        return len(self.direct.intersection(roster) - {me}) >= len(roster) - (me in roster)

    def heard(self, src: int, hb: ac.Heartbeat, now: float) -> None:
        """A heartbeat of this epoch from roster member ``src``, received at ``now``.  Each
        committed heartbeat bounds the plan time from above (``now - plan_age``, or ``now``
        when the age is not sent); the least bound is kept (the order of hearing does not
        matter)."""
        self.direct.add(src)
        if hb.committed:
            t = now - (hb.plan_age if hb.plan_age is not None else 0.0)
            self.planned[src] = min(self.planned.get(src, math.inf), t)
        if hb.phase in PAST_TRANSIT:
            self.done.add(src)
        if hb.phase == "arrived":
            self.settled.add(src)

    def legs_end(self, legs: dict[int, float], t0: float,
                 after: dict[int, tuple[int, ...]] | None = None) -> float:
        """When the legs ``{member: time it needs from its plan}`` should all be over:
        ``-inf`` for a member heard past its leg, its plan bound plus its time for one heard
        planning, ``inf`` for one heard (in range) but not planning yet, and for one never
        heard directly (out of acoustic range: its heartbeats do not reach me) the own plan
        ``t0`` plus its time - the ``"own"`` reading, right there because out of range the
        commit gate is the agreement (:func:`shoal.vehicle.pace.may_commit`).
        ``after``: for each member, the members whose plans its right-of-way wait counts
        from (:func:`shoal.vehicle.rightofway.start_base`): its leg starts no earlier than
        the latest of theirs as heard (one not heard planning: ``t0``, as that wait counts it)."""
        end = -math.inf
        for j, need in legs.items():
            if j in self.done:
                continue
            start = max(self.start(j, t0), self.latest_plan((after or {}).get(j, ()), t0))
            end = max(end, start + need)
        return end

    def latest_plan(self, members, t0: float) -> float:
        """The latest heard plan time of ``members`` not yet past their legs, one not heard
        planning counting as ``t0`` (``-inf`` for none): the base a right-of-way wait
        counts from (:func:`shoal.vehicle.rightofway.start_base`)."""
        return max((self.planned.get(k, t0) for k in members if k not in self.done),
                   default=-math.inf)

    def start(self, j: int, t0: float) -> float:
        """Member ``j``'s plan time as far as heard (:meth:`legs_end`)."""
        return self.planned.get(j, math.inf if j in self.direct else t0)


def near_legs(ctx, with_me: bool = False) -> dict[int, float]:
    """``{member: s from its plan to the end of its leg}`` for the other members (and
    myself, ``with_me``) whose slots are within the settle loop's camera reach of mine: the
    leg at ``SETTLE_SPEED`` of full speed, a half turn, a margin, plus the member's start
    delay and side step of the right-of-way schedule
    (:func:`shoal.vehicle.rightofway.extra_s`).  The longest of them, with mine, is the
    ``"own"`` wait (:func:`shoal.vehicle.controllers.transit_all_s`)."""
    v, plan = ctx.sc.vehicle, ctx.plan
    me = np.asarray(plan.slot[ctx.me], dtype=float)
    reach = SECTOR_RANGE * ctx.sc.camera.range_m
    tail = 180.0 / v.yaw_rate_deg_s + SETTLE_MARGIN_S
    late = rightofway.extra_s(ctx)
    return {j: d / (SETTLE_SPEED * v.max_speed) + late.get(j, 0.0) + tail
            for j, (d, _) in plan.legs.items()
            if (with_me or j != ctx.me)
            and float(np.hypot(*(np.asarray(plan.slot[j], dtype=float) - me))) <= reach}


def heard_wait(ctx, t0: float, cap: float, quorum: int | None = None
               ) -> Generator[Request, object, None]:
    """``settle_wait = "heard"``: wait until every near member's leg should be over by what
    its heartbeats said (:class:`LegClock` in ``ctx.peers``; own plan at ``t0``), at most
    until ``cap`` (sim time); with a ``quorum`` (``"done"``) also until that many near members (or all of
    them, if fewer) are heard past their legs.  Looks again every ``POLL_S``."""
    legs, after = near_legs(ctx), rightofway.afters(ctx)
    need = min(quorum, len(legs)) if quorum is not None else None
    while True:
        now = yield Wait(0.0)
        due = min(ctx.peers.legs_end(legs, t0, after), cap)
        if due <= now + 1e-9 or (need and len(ctx.peers.done.intersection(legs)) >= need):
            return
        yield Wait(min(due - now, POLL_S))


def only_done(ctx, seen: dict) -> dict:
    """``settle_wait = "done"``: of a loop's sightings (keyed by ord), the members heard past
    their legs (the others are most likely still on their way: a loop that counted them
    would settle on where they were)."""
    done = ctx.peers.done
    ords = {ctx.plan.ord_of[j] for j in done if j in ctx.plan.ord_of}
    return {o: p for o, p in seen.items() if o in ords}


__all__ = ["PAST_TRANSIT", "POLL_S", "SETTLE_QUORUM", "LegClock", "heard_wait", "near_legs",
           "only_done"]
