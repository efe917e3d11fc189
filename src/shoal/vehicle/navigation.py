"""The motion side of one vehicle: compass and odometry from its Senses, the scan, and the
mission of an agreed plan (transit, then the controller's loop), each run as a procedure
by the :class:`Driver` (docs/vehicle.md).

It owns the driver's timer ``cmd``, the plans this vehicle made (``plans``, by epoch) and
the current one's motion context; the vehicle decides when to scan and which plan to fly.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from shoal import wire
from shoal.scenario import Scenario

from .controllers import mission
from .driver import Driver
from .loop import control_loop
from .motion import MotionContext
from .planning import Algorithms, EpochPlan
from .port import Port
from .retrace import Trail, go_back
from .scan import ScanResult, scan


class Navigation:
    def __init__(self, port: Port, sc: Scenario, algo: Algorithms, peers=None):
        self.p, self.sc, self.algo, self.peers = port, sc, algo, peers
        self.driver = Driver(sc, port.cmd, lambda at: port.timer("cmd", at), self._odometry)
        self.plan: EpochPlan | None = None
        self.plans: dict = {}
        self.ctx: MotionContext | None = None
        self.last_scan: ScanResult | None = None
        self.outcome: str | None = None
        self.compass = 0.0
        self._odo = np.zeros(2)
        self.trail = Trail()  # where the moves since the last scan began (retrace.py)
        #: a plan made before this vehicle saw its epoch's agreement and not agreed since:
        #: the next rescan first goes back to the scan spot (strategy.early_abandon)
        self.undo: EpochPlan | None = None

    def timers(self) -> dict:
        return {"cmd": lambda: self.driver.on_deadline(self.p.now)}

    def _odometry(self) -> np.ndarray:
        return self._odo.copy()

    def on_sense(self, s: wire.Sense, started: bool) -> None:
        self.compass = float(s.compass_deg)
        self._odo += np.asarray(s.odom, dtype=float)
        if started:
            self.driver.on_sense(s, self.p.now)

    def stop(self) -> None:
        """Drop the plan and whatever procedure runs (a running move is stopped)."""
        self.driver.abort()
        self.plan = self.ctx = None
        self.outcome = None

    def rescan(self, ids, done: Callable[[ScanResult], None]) -> None:
        """A new epoch: odometry from here, and a 360-degree scan - after the way back to
        the last scan spot if :attr:`undo` holds a plan (:mod:`.retrace`)."""
        self.driver.run(self._rescan(ids), self._keeping("last_scan", done), self.p.now)

    def _rescan(self, ids):
        """(A way back cut short by yet another epoch is taken up again by the next rescan:
        the trail and the odometry are kept until it is over.)"""
        if self.undo is not None and self.trail.points:
            ctx = self._context(self.undo)
            moves = yield from go_back(self.trail, self._odometry, ctx.watch)
            self.p.counters["retrace_moves"] += moves
        self.undo = None
        self.trail.clear()
        self.zero_odometry()
        return (yield from scan(self.p.vid, set(ids), self.compass))

    def _keeping(self, attr: str, done: Callable):
        """``done`` of a procedure, keeping its result in ``self.<attr>`` first."""
        def on_done(value) -> None:
            setattr(self, attr, value)
            done(value)
        return on_done

    def take(self, plan: EpochPlan) -> None:
        """``plan`` is this epoch's plan (placed in it or not)."""
        self.plan = self.plans[plan.epoch] = plan

    def fly(self, done: Callable[[str], None], loop: str | None = None) -> None:
        """Run the plan's mission (or only its controller ``loop`` from here)."""
        self.ctx = self._context(self.plan)
        proc = mission(self.ctx) if loop is None else control_loop(self.ctx, loop)
        self.driver.run(self.trail.track(proc, self._odometry), self._keeping("outcome", done),
                        self.p.now)

    def zero_odometry(self) -> None:
        self._odo[:] = 0.0

    def _context(self, plan: EpochPlan) -> MotionContext:
        me = self.p.vid
        return MotionContext(
            me=me, plan=plan, sc=self.sc, algo=self.algo, compass=lambda: self.compass,
            position=lambda: np.asarray(plan.positions[me]) + self._odo,
            set_phase=self.p.set_phase, peers=self.peers)
