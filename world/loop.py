"""The world's loop through the sim-time barrier (docs/sync.md): one World, one Bus.

Per iteration: controls, inbound (Cmd / Tx / Ack / Recorded to the barrier), liveliness,
the process faults due, the barrier (block until every vehicle's outputs for this state are
in), the outputs that take effect now, the stop check, ``World.step()`` and its messages
with the Step marks, the rtf cap.  Every wall second is charged to what held it back
(:class:`Limits`).  ``world/process.py`` owns the zenoh session and the command line.
"""

from __future__ import annotations

import sys
import time

import msgspec

from shoal import formation, keys, wire
from shoal import scenario as sc
from shoal.world import barrier
from shoal.world.pacing import Limits, Pacer
from shoal.world.stalls import StallWatch
from shoal.world.tally import Tally

#: world messages the recorder may be behind before the world waits for it
RECORD_WINDOW = 50_000


class Loop(StallWatch):
    """Drives one World over one Bus (``world/process.py``) through the sim-time barrier
    (world/barrier.py), until ``stop`` (a StopFlag) is set; keeps the adapter's own counters
    for world.json."""

    def __init__(self, world, bus, scenario: sc.Scenario, run: str,
                 stop, pacer_factory=Pacer, auto_stop: bool = True,
                 clock=time.monotonic):
        self.world, self.bus, self.scenario, self.run = world, bus, scenario, run
        self.stop, self.pacer_factory, self.clock = stop, pacer_factory, clock
        self.auto_stop = auto_stop
        self.pacer: Pacer | None = None
        self.barrier = barrier.Barrier(world.ids, scenario.world.dt,
                                       sc.reaction_steps(scenario))
        if scenario.run.sync == "none":  # nobody is waited for (docs/sync.md)
            for vid in self.barrier.peers:
                self.barrier.set_state(vid, barrier.STALLED)
        self.sched = sorted((f for f in scenario.faults if f.kind in barrier.PROCESS_FAULTS),
                            key=lambda f: f.at_s)
        self.paused_until: dict[int, float] = {}
        self.restarting: dict[int, bool] = {}  # vid -> its old token has gone
        self.limits = Limits()
        self.n = Tally()  # the loop's own counters for world.json
        self.recorded: int | None = None  # world messages the recorder has (None: none)
        self.started = self.stopped = False
        self.stop_reason = ""

    # -- inbound
    def handle_controls(self) -> None:
        for data in self.bus.controls():
            self.n.received["ctl"] += 1
            try:
                ctl = wire.decode(data, wire.Ctl)
            except wire.WireError as e:
                self.n.drops["ctl"][e.reason] += 1
                continue
            if ctl.cmd == "start":
                self.started = True
            elif ctl.cmd == "stop":
                self.stopped, self.stop_reason = True, "ctl"
            else:
                self.apply_fault(ctl.fault)

    def apply_fault(self, fault) -> None:
        try:
            if not isinstance(fault, dict):
                raise ValueError("Ctl fault without a fault table")
            self.world.apply_fault(fault)
        except Exception as e:  # a bad fault from the bus must not kill the world
            self.n.drops["ctl"]["bad_fault"] += 1
            print(f"shoal world: fault {fault!r} refused: {e}", file=sys.stderr)
            return
        self.n.faults.append({"t": float(self.world.t), **fault})

    def handle_inbound(self, timeout: float = 0.0) -> int:
        """Hand what arrived to the barrier (or, before the clock runs, nowhere)."""
        got = self.bus.inbound(timeout)
        for kind, key, data in got:
            self.n.received[kind] += 1
            if kind == "rec":
                self._recorded(data)
                continue
            parsed = keys.parse_sync(key) if kind in keys.SYNC_KINDS_OUT else keys.parse_agent(key)
            if parsed is None or parsed[1] != kind:
                self.n.drops[kind]["bad_key"] += 1
                continue
            if kind == keys.SYNC_KIND_OUT:
                self._ack(parsed[0], data)
            elif kind == keys.SYNC_KIND_BUSY:
                self._busy(parsed[0], data)
            else:
                self._output(int(parsed[0]), kind, data)
        return len(got)

    def _output(self, vid: int, kind: str, data: bytes) -> None:
        """A Cmd / Tx: one that does not decode goes to the world at once (which drops and
        counts it, as ever); a valid one waits in the barrier for its step if it is the
        next of its vehicle's numbering; anything else on its key is not from the vehicle's
        process (a fuzzer's packet): counted as foreign, and it takes effect at once."""
        try:
            msg = wire.decode_from(data, wire.Cmd if kind == "cmd" else wire.Tx, vid)
        except wire.WireError:
            self.world.handle(vid, kind, data)
            return
        peer = self.barrier.peers.get(vid)
        if peer is not None and peer.state == barrier.STALLED:  # not waited for: at once
            self.world.handle(vid, kind, data)
            peer.taken(kind)
        elif not self.barrier.expects(vid, kind, msg.seq):
            self.n.foreign[kind] += 1  # not its vehicle's process (a fuzzer, a replay)
            self.world.handle(vid, kind, data)
        else:
            self.barrier.output(vid, kind, data)

    def _ack(self, vid: int, data: bytes) -> None:
        try:
            ack = wire.decode_from(data, wire.Ack, vid)
        except wire.WireError as e:
            self.n.drops["ack"][e.reason] += 1
            return
        if vid not in self.barrier.peers:
            self.n.drops["ack"]["invalid"] += 1
            return
        self.barrier.peers[vid].heard()
        for st in self.barrier.ack(vid, ack, self.world.steps):
            self.bus.publish(keys.sync(self.run, vid, keys.SYNC_KIND_IN), st, sync=True)

    def _busy(self, vid: int, data: bytes) -> None:
        """The vehicle's process runs (docs/sync.md "Hangs"): it is slow, not hung."""
        try:
            wire.decode_from(data, wire.Busy, vid)
        except wire.WireError as e:
            self.n.drops["busy"][e.reason] += 1
            return
        p = self.barrier.peers.get(vid)
        if p is None:
            self.n.drops["busy"]["invalid"] += 1
            return
        p.silent = 0.0

    def _recorded(self, data: bytes) -> None:
        try:
            self.recorded = wire.decode(data, wire.Recorded).world_msgs
        except wire.WireError as e:
            self.n.drops["rec"][e.reason] += 1

    def handle_liveliness(self) -> None:
        for vid, alive in self.bus.liveliness():
            rec = {"vehicle": vid, "t": float(self.world.t)}
            (self.n.appeared if alive else self.n.vanished).append(rec)
            peer = self.barrier.peers.get(vid)
            if peer is None:
                continue
            if vid in self.restarting:
                if not alive:
                    self.restarting[vid] = True
                elif self.restarting[vid]:  # the new process is up: wait for it from now on
                    del self.restarting[vid]
                    self.barrier.reincarnate(vid)
                continue
            if not alive and peer.state not in (barrier.DEAD,):
                # a death no fault scheduled: nondeterministic by nature (docs/sync.md)
                self.event("vanished", {"vehicle": vid})
                self.world.link_lost(vid)
                self.barrier.set_state(vid, barrier.DEAD)

    def event(self, kind: str, detail: dict) -> None:
        self.bus.publish(keys.world(self.run, "event"),
                         wire.Event(t=float(self.world.t), kind=kind, detail=detail))

    # -- the barrier
    def process_faults(self) -> bool:
        """Scheduled kill / restart / pause due now, and pauses that end now (as the
        in-process runner).  False while a vehicle concerned has not acknowledged every
        step it was sent (it must be where the in-process vehicle is when it is hit)."""
        t, step = self.world.t, self.world.steps
        for vid, until in sorted(self.paused_until.items()):
            if until <= t + 1e-9:
                del self.paused_until[vid]
                self.resume(vid, step)
        while self.sched and self.sched[0].at_s <= t + 1e-9:
            f = self.sched[0]
            vid = int(f.vehicle)
            p = self.barrier.peers[vid]
            if p.state == barrier.SYNC and (p.unacked or p.acks):
                return False
            self.sched.pop(0)
            if p.state == barrier.DEAD and f.kind == "restart":  # a dead one comes back
                self.barrier.set_state(vid, barrier.RESTARTING)
                self.restarting[vid] = True  # its old token is gone already
            elif p.state == barrier.DEAD:
                continue
            elif f.kind in ("kill", "restart"):
                self.barrier.set_state(vid, barrier.DEAD if f.kind == "kill"
                                       else barrier.RESTARTING)
                self.world.link_lost(vid)
                if f.kind == "restart":
                    self.restarting[vid] = False
            elif f.kind == "pause":
                self.barrier.set_state(vid, barrier.PAUSED)
                self.paused_until[vid] = t + float(f.duration_s or 0.0)
            self.n.faults.append({"t": t, "kind": f.kind, "vehicle": vid, "source": "world"})
            self.event("fault", {"kind": f.kind, "vehicle": vid, "source": "world"})
        return not self.restarting

    def wait_fault(self) -> None:
        """Block briefly while a process fault waits for its vehicle (its last Ack, or a
        restarted process's token); past ``run.stall_grace_s`` of wall time the vehicle
        is declared stalled (a restart that never came up: dead) and the world goes on."""
        vid = next(iter(self.restarting), None)
        if vid is None:
            vid = int(self.sched[0].vehicle)
        t0 = self.clock()
        self.handle_inbound(timeout=0.02)
        self.handle_liveliness()
        waited = self.clock() - t0
        self.limits.charge(f"vehicle {vid}", waited)
        self.tell_waiting([vid])
        p = self.barrier.peers[vid]
        run = self.scenario.run
        why = p.overdue(waited, run.stall_grace_s, run.busy_limit_s)
        if why is None:
            return
        self._stalled(vid, p.waited, f"waited for it: {why}")
        p.heard()
        if vid in self.restarting:
            del self.restarting[vid]
            self.barrier.set_state(vid, barrier.DEAD)
        else:
            self.barrier.set_state(vid, barrier.STALLED)

    def resume(self, vid: int, step: int) -> None:
        """A pause ends: what the vehicle was sent meanwhile, then one Step for it all."""
        p = self.barrier.peers[vid]
        p.state = barrier.SYNC
        held, p.held = p.held, []
        for key, msg in held:
            self.bus.publish(key, msg)
            self.barrier.sent(vid, "sense" if type(msg) is wire.Sense else "rx")
        self.bus.publish(keys.sync(self.run, vid, keys.SYNC_KIND_IN),
                         self.barrier._mark(p, step), sync=True)
        self.event("resume", {"vehicle": vid})

    def wait_barrier(self, k: int) -> bool:
        """Block (briefly) while a vehicle or the recorder holds state ``k`` back; True
        when the world may step.  Charges the wait to whoever it was for."""
        who = self.barrier.waiting_for(k)
        if not who and not self.recorder_behind():
            return True
        t0 = self.clock()
        self.handle_inbound(timeout=0.02)
        self.handle_liveliness()
        waited = self.clock() - t0
        if who:  # shared by the vehicles it was for
            for vid in who:
                self.limits.charge(f"vehicle {vid}", waited / len(who))
            self.check_stalls(who, waited)
            self.tell_waiting(who)
        else:
            self.limits.charge("recorder", waited)
        return False

    def recorder_behind(self) -> bool:
        return self.recorded is not None and \
            self.bus.published - self.recorded > RECORD_WINDOW

    def apply_due(self) -> None:
        """The vehicles' outputs that take effect at this state, in (id, order) order."""
        for vid, kind, data in self.barrier.take_due(self.world.steps):
            if kind == "status":
                self.barrier.peers[vid].status = data
                continue
            try:
                self.world.handle(vid, kind, data)
            except Exception as e:  # World.handle promises not to raise; never die of input
                self.n.drops[kind]["error"] += 1
                print(f"shoal world: {kind} from vehicle {vid} raised {e!r}", file=sys.stderr)

    def complete(self) -> bool:
        """The formation is complete by the Statuses in effect, every fault healed."""
        if self.sched or self.paused_until or self.restarting or \
                self.world.t + 1e-9 < sc.settle_time(self.scenario):
            return False
        peers = self.barrier.peers
        live = {v for v, p in peers.items() if p.state != barrier.DEAD}
        return formation.complete({v: peers[v].status for v in live}, live)

    # -- outbound
    def publish_step(self, outbound) -> None:
        """One step's messages (held for a paused vehicle), then the Step marks."""
        rtf = self.pacer.achieved(self.world.t) if self.pacer else 0.0
        peers, touched = self.barrier.peers, set()
        for key, msg in outbound:
            dst = getattr(msg, "dst", None)
            if dst is not None:
                p = peers.get(int(dst))
                if p is not None and p.state == barrier.PAUSED:
                    p.held.append((key, msg))
                    continue
                if p is not None and p.state in (barrier.SYNC, barrier.STALLED):
                    self.barrier.sent(p.vid, "sense" if type(msg) is wire.Sense else "rx")
                    touched.add(p.vid)
            elif isinstance(msg, wire.Clock):
                msg = msgspec.structs.replace(msg, rtf=min(rtf, 1e6),
                                              limit=self.limits.current())
            self.bus.publish(key, msg)
        for st in self.barrier.steps_to_send(self.world.steps, touched):
            self.bus.publish(keys.sync(self.run, st.dst, keys.SYNC_KIND_IN), st, sync=True)

    # -- phases
    def wait_for_start(self, autostart: bool) -> None:
        self.started = autostart
        while not (self.started or self.stopped or self.stop.is_set()):
            self.handle_controls()
            self.handle_inbound()
            self.handle_liveliness()
            self.stop.wait(0.01)

    def run_clock(self) -> None:
        if self.stopped or self.stop.is_set():
            self.stop_reason = self.stop_reason or "signal"
            return
        self.pacer = self.pacer_factory(sc.rtf_cap(self.scenario))
        self.event("start", {})
        max_t = self.scenario.run.max_sim_s
        while True:
            self.handle_controls()
            if self.stopped:
                break
            if self.stop.is_set():
                self.stop_reason = "signal"
                break
            self.handle_inbound()
            self.handle_liveliness()
            if not self.process_faults():
                self.wait_fault()
                continue
            if not self.wait_barrier(self.world.steps):
                continue
            self.apply_due()
            if self.auto_stop and self.complete():
                self.stop_reason = "complete"
                break
            if self.world.t >= max_t - 1e-9:
                self.stop_reason = "max_sim_s"
                break
            t0 = self.clock()
            self.publish_step(self.world.step())
            self.limits.charge("world", self.clock() - t0)
            self.limits.charge("rtf cap", self.pacer.wait(self.world.t))
        self.end_barrier()
        self.event("stop", {"reason": self.stop_reason})

    def end_barrier(self) -> None:
        """Before the world exits: every vehicle has handled every step it was sent (so
        what it published is on the bus, as in-process), at most ``stall_grace_s``; what a
        paused vehicle was held is published (it is part of the record)."""
        deadline = self.clock() + self.scenario.run.stall_grace_s
        while self.barrier.all_acked() and self.clock() < deadline and not self.stop.is_set():
            self.handle_inbound(timeout=0.02)
        for p in self.barrier.peers.values():
            for key, msg in p.held:
                self.bus.publish(key, msg)
            p.held = []

    def report(self) -> dict:
        finish = getattr(self.world, "finish", None)
        if callable(finish):
            finish()
        rep = dict(self.world.report())
        rep["drops"] = self.n.merged_drops(rep.get("drops"))
        wall = self.pacer.elapsed() if self.pacer else 0.0
        rep.update({
            "run": self.run, "sim_s": float(self.world.t), "steps": int(self.world.steps),
            "wall_s": wall, "rtf_target": self.scenario.run.rtf,
            "rtf_achieved": self.pacer.achieved(self.world.t) if self.pacer else 0.0,
            "stop_reason": self.stop_reason,
            "bus": {"received": dict(self.n.received), "published": self.bus.published,
                    "sync_published": self.bus.sync_published},
            "liveliness": {"appeared": self.n.appeared, "vanished": self.n.vanished},
            "ctl_faults": self.n.faults,
            "sync": {"limits_s": self.limits.totals(), "limited_by": self.limits.top(),
                     "stalled": self.n.stalled, "ignored": self.barrier.ignored,
                     "foreign": dict(self.n.foreign),
                     "reaction_steps": self.barrier.r},
        })
        return rep
