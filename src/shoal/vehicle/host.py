"""One vehicle host: a :class:`Vehicle` with its timers, power-on, outbound numbering and
counters, driven one world step at a time (sans-IO; docs/sync.md).

Both drivers of a vehicle are adapters of this host and do only IO: the agent process
(``shoal.agents.process``: Zenoh in, the world's ``Step`` marks where a step ends, Zenoh
out) and the in-process runner (``shoal.launch.inproc``: the world's step outputs handed
over directly).  So a vehicle behaves the same in both, bit for bit.

:meth:`Host.deliver` handles world step ``j`` (sim time ``t_j``):

1. timers due at an earlier step that has not been delivered (the vehicle got nothing
   then) fire first, each at its own step's time, in ``(deadline, name)`` order;
2. the step's Senses in order (``now`` = ``Sense.t``; the first message of a fresh
   vehicle powers it on: a Sense is handled before ``Start``, so it knows its compass);
3. the step's receptions in arrival order: one ``RxBatch`` (``now`` = the last ``Rx.t``),
   or an ``RxEvent`` for a single one or while the vehicle is not yet powered on;
4. timers due by ``t_j`` (``now`` = ``t_j``), smallest ``(deadline, name)`` first, a timer
   set while firing and already due included.

It returns the messages the vehicle published, in order (``Cmd``, ``Tx``, ``Status``).  A
timer fires at the first world step whose time is at or after its deadline
(:func:`step_of`): the world knows from the host's :meth:`next_timer` when that is.
"""

from __future__ import annotations

import math

import msgspec

from shoal import wire
from shoal.scenario import Scenario

from .events import Publish, RxBatch, RxEvent, SendCmd, SenseEvent, SetTimer, Start, TimerEvent
from .events import Transmit as _Transmit
from .machine import Vehicle

#: timers fired in one delivery, at most (a vehicle that re-arms a due timer forever)
MAX_TIMER_FIRES = 10_000


def step_of(at: float, dt: float) -> int:
    """The first world step ``j`` (time ``j * dt``, as the world computes it) with
    ``at <= j * dt``: the step at which a timer with deadline ``at`` fires."""
    if at <= 0.0:
        return 0
    j = max(0, math.ceil(at / dt))
    while j > 0 and (j - 1) * dt >= at:
        j -= 1
    while j * dt < at:
        j += 1
    return j


class Host:
    """One vehicle and everything around it that is not IO (see the module docstring)."""

    __slots__ = ("vid", "vehicle", "dt", "timers", "started", "tx_seq", "cmds", "received",
                 "drops", "_out", "_now", "last_status", "fired")

    def __init__(self, vid: int, scenario: Scenario, rng, *, vehicle=None,
                 dt: float | None = None):
        """``vehicle``: an already built state machine (anything with ``handle``) instead
        of a fresh :class:`Vehicle`; ``dt``: the world step if not the scenario's."""
        self.vid = int(vid)
        self.vehicle = vehicle if vehicle is not None else Vehicle(vid, scenario, rng)
        self.dt = float(dt) if dt is not None else scenario.world.dt
        self.timers: dict[str, float] = {}
        self.started = False
        self.tx_seq = 0
        self.cmds = 0
        self.received = 0
        self.drops: dict[str, int] = {}
        self.last_status: wire.Status | None = None
        self.fired = 0
        self._out: list = []
        self._now = 0.0

    # ------------------------------------------------------------------ input
    def drop(self, reason: str) -> None:
        """A message for this vehicle that did not decode (counted in its Status)."""
        self.received += 1
        self.drops[reason] = self.drops.get(reason, 0) + 1

    def next_timer(self) -> float | None:
        """The earliest pending timer deadline (None: no timer)."""
        return min(self.timers.values()) if self.timers else None

    def deliver(self, step: int, t: float, senses=(), rxs=()) -> list:
        """Handle world step ``step`` (see the module docstring); the published messages."""
        self._out = []
        self._fire(lambda at: step_of(at, self.dt) < step, None)
        for s in senses:
            self._message(SenseEvent(s), float(s.t))
        if rxs:
            self.received += len(rxs)
            if len(rxs) > 1 and self.started:
                self._handle(RxBatch(tuple(rxs)), float(rxs[-1].t))
            else:
                for rx in rxs:
                    self.received -= 1
                    self._message(RxEvent(rx), float(rx.t))
        self._fire(lambda at: at <= t, t)
        out, self._out = self._out, []
        return out

    def _message(self, event, now: float) -> None:
        self.received += 1
        if not self.started:
            self.started = True
            if isinstance(event, SenseEvent):  # the compass first, then power on
                self._handle(event, now)
                event = None
            self._handle(Start(), now)
        if event is not None:
            self._handle(event, now)

    def _fire(self, due, now: float | None) -> None:
        """Fire timers while ``due(deadline)``; at ``now``, or at each timer's own step."""
        for _ in range(MAX_TIMER_FIRES):
            if not self.timers or not self.started:
                return
            at, name = min((a, n) for n, a in self.timers.items())
            if not due(at):
                return
            del self.timers[name]
            self.fired += 1
            self._handle(TimerEvent(name), now if now is not None
                         else step_of(at, self.dt) * self.dt)

    # ------------------------------------------------------------------ output
    @property
    def now(self) -> float:
        """The sim time of the last thing it handled."""
        return self._now

    def adopt(self, plan, now: float, loop: str | None = None) -> list:
        """Power on straight into ``plan`` (``Vehicle.adopt_plan``: benches and controller
        tests); the published messages."""
        self._out = []
        self.started = True
        self._now = now
        self._take(self.vehicle.adopt_plan(plan, now, loop), now)
        out, self._out = self._out, []
        return out

    def _handle(self, event, now: float) -> None:
        self._now = now
        self._take(self.vehicle.handle(event, now), now)

    def _take(self, actions, now: float) -> None:
        for a in actions:
            if isinstance(a, SendCmd):
                self.cmds += 1
                self._out.append(a.cmd)
            elif isinstance(a, _Transmit):
                self.tx_seq += 1
                self._out.append(wire.Tx(src=self.vid, dst=a.dst, seq=self.tx_seq, t=now,
                                         payload=a.payload))
            elif isinstance(a, Publish):
                self._out.append(self.status(a.status))
            elif isinstance(a, SetTimer):
                self.timers[a.name] = a.at

    def status(self, st: wire.Status, note: str | None = None) -> wire.Status:
        """``st`` with the host's counters (drops by reason, messages received)."""
        counters = dict(st.counters)
        counters.update({f"adapter_drop_{k}"[:64]: v for k, v in self.drops.items()})
        counters["adapter_received"] = self.received
        st = msgspec.structs.replace(st, counters=counters,
                                     **({"note": note} if note is not None else {}))
        self.last_status = st
        return st
