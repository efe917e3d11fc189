"""The vehicle: a sans-IO state machine, ``Vehicle.handle(event, now) -> list[action]``.

It routes between four protocols, each owning its state and timers and sharing only the
:class:`~shoal.vehicle.port.Port` (docs/vehicle.md has the state diagram, docs/protocol.md
the packets and the safety argument):

* :class:`~shoal.vehicle.tables.TableSharing` — the own table out, the others' in, repairs;
* :class:`~shoal.vehicle.heartbeats.Heartbeats` — membership and heartbeats;
* :class:`~shoal.vehicle.coordination.Epochs` — epoch changes, joins, the coordinator;
* :class:`~shoal.vehicle.navigation.Navigation` — compass, odometry, scan and mission.

The flow of one epoch:

    scan -> share -> plan -> transit -> (adwcc) -> arrived        (controller "hybrid")
    scan -> share -> plan -> consensus -> arrived                  (controller "consensus")

with, at any time, an *epoch* change: a roster member silent past ``lost_after_s``, a
vehicle asking to (re)join, or a digest conflict makes the coordinator (lowest live member)
announce a new epoch; every member of its roster stops, rescans, shares and replans.  A
vehicle left out of a roster goes to ``rejoin`` and asks to be let in.

Pure: no IO, no clock (``now`` is the sim time of the last message, given by the adapter),
randomness only from the generator passed in (timer jitter).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from shoal import policy, wire
from shoal.ids import vehicle_ids
from shoal.plugins import PluginError
from shoal.scenario import Scenario

from . import acoustic as ac
from . import hbtab, pace, rocks
from .blocked import BlockedSlot
from .coordination import Epochs
from .events import Event, Publish, RxBatch, RxEvent, SenseEvent, Start, TimerEvent, Transmit
from .heartbeats import Heartbeats
from .legclock import LegClock
from .mac import make_mac
from .navigation import Navigation
from .planning import Algorithms, EpochPlan, default_algorithms, make_plan
from .port import Port
from .radio import DATA, TxQueue
from .scan import ScanResult
from .tables import TableSharing

STATUS_S = 2.0
#: counter of a decoded packet's kind, by its type (what ``ac.kind_of`` names its bytes)
_RX_COUNTER = {ac.TabFragment: "rx_tab", ac.Heartbeat: "rx_hb", ac.EpochAnnounce: "rx_epoch",
               ac.Join: "rx_join", hbtab.HbTab: "rx_hbtab"}


class Vehicle:
    """The whole on-board logic of vehicle ``vid`` (see the module docstring)."""

    def __init__(self, vid: int, scenario: Scenario, rng: np.random.Generator,
                 algo: Algorithms | None = None):
        sc = scenario
        ac.check_capacity(sc.channel.max_packet_bytes, sc.swarm.count)
        self.vid, self.sc, self.rng = int(vid), sc, rng
        self.ids = tuple(int(v) for v in vehicle_ids(sc.swarm.count))
        if self.vid not in self.ids:
            raise ValueError(f"vehicle id {vid} not in 1..{sc.swarm.count}")
        self.algo = algo if algo is not None else default_algorithms()
        self.started = False
        self.note = ""
        self._id_set = frozenset(self.ids)
        mac = make_mac(self.vid, sc)
        p = self.p = Port(self.vid, rng, TxQueue(sc.channel.bitrate_bps, mac,
                                                 fill=pace.slotted(sc, mac),
                                                 pair_max=pace.pair_bytes(sc, mac)),
                          self._publish)
        p.roster = self.ids
        self.legs = LegClock()
        self._planned_at: float | None = None  # when this epoch's plan was made
        self.nav = Navigation(p, sc, self.algo, self.legs)
        self.beats = Heartbeats(p, sc, self._sharing_view, self._on_beat, self._plan_age)
        self.tables = TableSharing(p, sc, lambda: self.members.live(p.roster, p.now))
        self.epochs = Epochs(p, sc, self.beats.members, self.ids, self._begin_epoch,
                             self._exclude)
        self.blocked = BlockedSlot(p, sc, self.epochs.ask_replan,
                                   lambda: p.set_phase("arrived"))
        self._timer_handlers = {**self.nav.timers(), **self.beats.timers(),
                                **self.blocked.timers(),
                                **self.tables.timers(), **self.epochs.timers(),
                                "status": self._on_status}

    # ------------------------------------------------------------------ read-outs
    now = property(lambda self: self.p.now)
    phase = property(lambda self: self.p.phase)
    epoch = property(lambda self: self.p.epoch)
    roster = property(lambda self: self.p.roster)
    counters = property(lambda self: self.p.counters)
    txq = property(lambda self: self.p.txq)
    members = property(lambda self: self.beats.members)
    sharing = property(lambda self: self.tables.sharing)
    plan = property(lambda self: self.nav.plan)
    plans = property(lambda self: self.nav.plans)
    ctx = property(lambda self: self.nav.ctx)
    outcome = property(lambda self: self.nav.outcome)
    last_scan = property(lambda self: self.nav.last_scan)
    driver = property(lambda self: self.nav.driver)
    max_n = property(lambda self: self.epochs.max_n)

    # ------------------------------------------------------------------ entry point
    def handle(self, event: Event, now: float) -> list:
        p = self.p
        p.out = []
        if type(event) is RxBatch:
            self._on_batch(event.rxs)  # each reception at its own time, then ``now``
            p.now = max(p.now, float(now))
        else:
            p.now = max(p.now, float(now))
            self._dispatch(event)
        self._flush()
        out, p.out = p.out, []
        return out

    def _dispatch(self, event: Event) -> None:
        if isinstance(event, Start):
            if not self.started:
                self._start()
        elif isinstance(event, SenseEvent):
            self._on_sense(event.sense)
        elif not self.started:
            pass
        elif isinstance(event, RxEvent):
            self._on_rx(event.rx)
        elif isinstance(event, TimerEvent):
            self._on_timer(event.name)

    def _on_batch(self, rxs) -> None:
        """An :class:`RxBatch`: the same as its RxEvents one by one at their own ``Rx.t``."""
        if not self.started:
            return
        for rx in rxs:
            t = float(rx.t)
            if t > self.p.now:
                self.p.now = t
            self._on_rx(rx)

    def _flush(self) -> None:
        p = self.p
        for payload, phase in p.txq.pop_due(p.now):
            p.out.append(Transmit(0, payload))
            kind = ac.kind_of(payload)
            p.counters["tx_packets"] += 1
            p.counters["tx_bytes"] += len(payload)
            p.counters[f"tx_packets_{phase}"] += 1
            p.counters[f"tx_bytes_{phase}"] += len(payload)
            p.counters[f"tx_{kind}"] += 1
            if kind in ("tab", "hbtab"):
                self.tables.sent(payload)
        if len(p.txq) and p.timers.get("tx") != float(p.txq.free_at):
            p.timer("tx", p.txq.free_at)  # (armed already: not again per message)

    def _on_timer(self, name: str) -> None:
        at = self.p.timers.get(name)
        if at is None or self.p.now < at - 1e-9:
            return  # stale or early: the live deadline stays armed
        del self.p.timers[name]
        handler = self._timer_handlers.get(name)  # "tx": only the flush after it
        if handler is not None:
            handler()

    # ------------------------------------------------------------------ status
    def status(self) -> wire.Status:
        p, sh, plan, ctx = self.p, self.sharing, self.plan, self.ctx
        digest = sh.digest if sh is not None and sh.digest else 0
        mine = plan is not None and self.vid in plan.ord_of
        return wire.Status(
            src=self.vid, t=p.now, phase=p.phase, epoch=p.epoch[0], coord=p.epoch[1],
            digest=f"{digest:08x}" if digest else "",
            ord=plan.ord_of[self.vid] if mine else None,
            slot=tuple(plan.slot[self.vid]) if mine else None,
            axis_deg=plan.axis_deg if plan is not None else None,
            members=tuple(plan.members) if plan is not None else tuple(p.roster),
            lost=tuple(sorted((set(self.ids) - set(p.roster))
                              | set(self.members.lost(p.roster, p.now)))),
            hampered=bool(ctx and ctx.hampered), escapes=ctx.escapes if ctx else 0,
            loops=ctx.loops if ctx else 0,
            counters={k: int(v) for k, v in sorted(p.counters.items())},
            note=self.note[:512])

    def _publish(self) -> None:
        self.p.out.append(Publish(self.status()))

    def _on_status(self) -> None:
        self._publish()
        self.p.timer("status", self.p.now + STATUS_S)

    def _sharing_view(self):
        return self.sharing, self.plan is not None

    def _plan_age(self) -> float | None:
        """How long ago this epoch's plan was made, for the heartbeats (None: not planned,
        or ``settle_wait = "own"``: nobody listens, and the heartbeat keeps its older
        layout)."""
        if self._planned_at is None or self.plan is None or not policy.of(self.sc).settle_heard:
            return None
        return self.p.now - self._planned_at

    def _on_beat(self) -> None:
        self.epochs.check_lost()

    # ------------------------------------------------------------------ lifecycle
    def _start(self) -> None:
        self.started = True
        self.members.grace(self.ids, self.p.now)
        self._begin_epoch((0, 0), self.ids)
        self.beats.start()
        self.p.timer("status", self.p.now + STATUS_S)

    def _begin_epoch(self, epoch: ac.Epoch, roster: Iterable[int]) -> None:
        p = self.p
        self.nav.stop()
        p.epoch, p.roster = epoch, tuple(sorted(set(roster)))
        self.epochs.saw(epoch)
        self.tables.begin()
        self.legs.begin()
        self._planned_at = None
        self.epochs.joiners.clear()
        p.txq.clear(DATA)
        self.tables.reset_backoff()
        self.members.grace(p.roster, p.now)
        p.counters["epochs"] += 1
        p.set_phase("scan")
        self.nav.rescan(self.ids, self._scan_done)

    def _exclude(self, epoch: ac.Epoch, roster) -> None:
        """Left out of a newer epoch (declared lost): stop and ask to rejoin."""
        p = self.p
        self.nav.stop()
        p.epoch, p.roster = epoch, tuple(sorted(roster))
        self.tables.drop()
        p.txq.clear(DATA)
        p.set_phase("rejoin")
        self.epochs.left_out()

    def _scan_done(self, res: ScanResult) -> None:
        p = self.p
        p.counters["frames_ok"] += res.frames_ok
        p.counters["headings_missed"] += res.headings_missed
        rock = rocks.entries(res.obstacles) if policy.of(self.sc).share_rocks else []
        rock = self.blocked.entries(rock)  # a slot this vehicle reported blocked, once
        own = self.tables.set_own(res.entries() + rock)
        p.set_phase("share")
        self.beats.sharing_started()
        self.tables.send_own(own)
        self.beats.soon()
        self._check_agreement()

    def _check_agreement(self) -> None:
        sh = self.sharing
        if sh is None or self.p.phase in ("lost", "rejoin"):
            return
        if self.plan is not None:
            if pace.watch_conflict(self.sc) and sh.conflict():
                self.epochs.conflict()  # committed before the agreement: still counts
            if self.nav.undo is not None and sh.agreed():
                self.nav.undo = None  # the epoch held: no way back (retrace.py)
            return
        if sh.conflict():
            self.epochs.conflict()
        if pace.may_commit(self.sc, sh, self.legs.single_hop(self.p.roster, self.vid)):
            self._commit()

    def _commit(self) -> None:
        p, sh = self.p, self.sharing
        try:
            plan = make_plan(sh.tables, p.roster, p.epoch, sh.digest, self.sc, self.algo)
        except PluginError as e:  # a plugin broke its contract: the run's failure
            self._failed(str(e))
            return
        except Exception as e:  # a planning failure must not kill the vehicle
            p.counters["plan_errors"] += 1
            self.note = f"plan failed: {type(e).__name__}: {e}"[:200]
            p.set_phase("lost")
            return
        self.nav.take(plan)
        self.nav.undo = plan if pace.undo_early(self.sc, sh) else None
        self._planned_at = p.now
        p.counters["plans"] += 1
        self.beats.soon()
        if self.vid not in plan.ord_of:
            self.note = "unplaced: outside the planned component of the perception graph"
            p.set_phase("lost")
            return
        p.set_phase("plan")
        self.nav.fly(self._mission_done)

    def adopt_plan(self, plan: EpochPlan, now: float, loop: str | None = None) -> list:
        """Skip scan and share and run ``plan`` (for benches and controller tests): the
        whole mission, or only the ``loop`` "adwcc" | "consensus" from the current spot."""
        p = self.p
        p.now = max(p.now, float(now))
        p.out = []
        self.started = True
        p.epoch, p.roster = plan.epoch, tuple(plan.members)
        self.tables.drop()
        self.nav.take(plan)
        self.members.grace(p.roster, p.now)
        self.nav.zero_odometry()
        self.nav.fly(self._mission_done, loop)
        self._flush()
        out, p.out = p.out, []
        return out

    def _failed(self, why: str) -> None:
        """A plugin failed (:mod:`shoal.plugins`): say so in phase "failed" (the launcher
        ends the run with it, naming this vehicle) and stay alive."""
        self.p.counters["plugin_errors"] += 1
        self.note = f"failed: {why}"[:300]
        self.p.set_phase("failed")

    def _mission_done(self, outcome: str) -> None:
        if outcome == "failed":
            self._failed(self.ctx.failure)
            return
        if outcome == "gave_up":
            self.note = f"gave up after {self.ctx.loops} loops"
        elif self.blocked.report(self.ctx):  # a new epoch asked: not arrived meanwhile
            self.note = "slot blocked: reported, re-plan asked"
            return
        self.p.set_phase("arrived")

    # ------------------------------------------------------------------ inputs
    def _on_sense(self, s: wire.Sense) -> None:
        if s.dst != self.vid:
            self.p.counters["sense_misaddressed"] += 1
            return
        self.nav.on_sense(s, self.started)

    def _on_rx(self, rx: wire.Rx) -> None:
        p = self.p
        if rx.dst not in (0, self.vid) or rx.src == self.vid or rx.src not in self._id_set:
            p.counters["rx_drop_address"] += 1
            return
        try:
            pkt = hbtab.decode(rx.payload)
        except ac.PacketError as e:
            p.counters[f"rx_drop_{e.reason}"] += 1
            return
        p.counters[_RX_COUNTER[type(pkt)]] += 1  # = f"rx_{ac.kind_of(rx.payload)}"
        self.members.heard(rx.src, p.now)
        self.legs.heard_from(rx.src)
        if isinstance(pkt, hbtab.HbTab):  # the fragment, then the heartbeat
            self._on_tab(pkt.frag)
            self._on_hb(rx.src, pkt.hb)
        elif isinstance(pkt, ac.TabFragment):
            self._on_tab(pkt)
        elif isinstance(pkt, ac.Heartbeat):
            self._on_hb(rx.src, pkt)
        elif isinstance(pkt, ac.EpochAnnounce):
            self.epochs.on_announce(pkt)
        elif isinstance(pkt, ac.Join):
            self.epochs.on_join(pkt)

    def _on_tab(self, f: ac.TabFragment) -> None:
        if self.tables.on_fragment(f):
            self.beats.soon()
            self._check_agreement()

    def _on_hb(self, src: int, hb: ac.Heartbeat) -> None:
        p = self.p
        self.epochs.saw(hb.epoch)
        if hb.epoch != p.epoch:
            self.epochs.on_other_epoch(src, hb.epoch)
            return
        if not p.in_roster(src):
            self.epochs.on_outsider(src)
            return
        if hb.nroster != len(p.roster):
            p.counters["rx_drop_roster"] += 1
            return
        self.members.report(src, p.now, p.roster, hb.ages_arr, hb.age_bits)
        self.legs.heard(src, hb, p.now)
        if self.sharing is not None:
            self.tables.on_heartbeat(src, hb)
            self._check_agreement()
