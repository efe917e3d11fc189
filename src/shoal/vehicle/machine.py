"""The vehicle: a sans-IO state machine, ``Vehicle.handle(event, now) -> list[action]``.

One object per vehicle wires the pieces together (docs/vehicle.md has the state diagram,
docs/protocol.md the packets and the safety argument):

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

import heapq
from collections import Counter
from collections.abc import Iterable

import numpy as np

from shoal import wire
from shoal.ids import vehicle_ids
from shoal.plugins import PluginError
from shoal.scenario import Scenario

from . import acoustic as ac
from . import rocks
from .controllers import mission
from .coordination import OPEN_DELAY, Coordination
from .driver import Driver
from .events import (
    Event,
    Publish,
    RxBatch,
    RxEvent,
    SendCmd,
    SenseEvent,
    SetTimer,
    Start,
    TimerEvent,
    Transmit,
)
from .mac import make_mac
from .membership import Membership, newer
from .motion import MotionContext, control_loop
from .planning import Algorithms, EpochPlan, default_algorithms, make_plan
from .radio import CONTROL, DATA, GUARD, TxQueue
from .scan import ScanResult, scan
from .share import Sharing

STATUS_S = 2.0
HB_SOON = (0.3, 1.2)  # s: jitter of an early heartbeat after a state change
REPAIR_OWN = (0.2, 1.0)  # s: jitter before an origin re-sends its own table on request
REPAIR_BASE, REPAIR_PER_N = 1.0, 0.1  # s: others wait U(base, base + per_n * N)
REPAIR_HOLDOFF = 1.5  # s: requests for a table just (re)sent are stale heartbeats
SHARE_HB_S = 3.0  # s: heartbeat period while sharing and not yet planned (they are the NACKs)
SHARE_RETX = 3.0  # s: first retransmission of the own table, doubled up to heartbeat_s
#: heartbeats at most one per HB_DUTY airtimes of a heartbeat: a big swarm's heartbeat
#: (1000 vehicles: 389 bytes, 6.5 s at 500 bit/s) sent every SHARE_HB_S would take all of the
#: modem's time and starve the tables (docs/scaling.md); small swarms are not affected
HB_DUTY = 2.5
RATE = {"join": 5.0, "announce": 3.0}
#: counter of a decoded packet's kind, by its type (what ``ac.kind_of`` names its bytes)
_RX_COUNTER = {ac.TabFragment: "rx_tab", ac.Heartbeat: "rx_hb", ac.EpochAnnounce: "rx_epoch",
               ac.Join: "rx_join"}


class Vehicle(Coordination):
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
        self.now = 0.0
        self.started = False
        self.phase = "scan"
        self.epoch: ac.Epoch = (0, 0)
        self.roster: tuple[int, ...] = self.ids
        self._id_set = frozenset(self.ids)
        self._rs_key: tuple[int, ...] | None = None
        self._rs: frozenset[int] = frozenset()
        self.max_n = 0
        self.sharing: Sharing | None = None
        self.plan: EpochPlan | None = None
        self.plans: dict[ac.Epoch, EpochPlan] = {}
        self.ctx: MotionContext | None = None
        self.last_scan: ScanResult | None = None
        self.outcome: str | None = None
        self.members = Membership(self.vid, sc.strategy.lost_after_s)
        self.counters: Counter[str] = Counter()
        self.txq = TxQueue(sc.channel.bitrate_bps, make_mac(self.vid, sc))
        self.driver = Driver(sc, self._cmd, lambda at: self._timer("cmd", at), self._odometry)
        self._out: list = []
        self._seq = 0
        self._timers: dict[str, float] = {}
        self._compass = 0.0
        self._odo = np.zeros(2)
        self._repairs: dict[int, tuple[float, float]] = {}
        self._repair_heap: list[tuple[float, int]] = []  # (due, origin), stale ones skipped
        self._repair_mask = 0  # the origins in _repairs, as a bit set over the roster
        self._tab_seen: dict[int, float] = {}  # last fragment of an origin heard or sent
        self._tab_heard: dict[int, float] = {}  # last fragment of an origin heard
        self._holders: set[int] = set()  # members whose heartbeat shows they hold my table
        self._last_ages = -1e18  # when a heartbeat last carried the age buckets
        self._last_hb = -1e18  # when a heartbeat was last queued
        self._gap: tuple[int, float] = (-1, 0.0)  # (roster size, least heartbeat spacing)
        self._retx = SHARE_RETX
        self._last: dict[str, float] = {}
        self._joiners: set[int] = set()
        self._seen_joins: set[tuple[int, int]] = set()
        self._announce: bytes | None = None
        self.note = ""

    # ================================================================ entry point
    def handle(self, event: Event, now: float) -> list:
        self._out = []
        if type(event) is RxBatch:
            self._on_batch(event.rxs)  # each reception at its own time, then ``now``
            self.now = max(self.now, float(now))
        else:
            self.now = max(self.now, float(now))
            self._dispatch(event)
        self._flush()
        out, self._out = self._out, []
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
            if t > self.now:
                self.now = t
            self._on_rx(rx)

    # ================================================================ plumbing
    def _cmd(self, action) -> int:
        self._seq += 1
        self._out.append(SendCmd(wire.Cmd(src=self.vid, seq=self._seq, t=self.now, action=action)))
        return self._seq

    def _timer(self, name: str, at: float) -> None:
        self._timers[name] = float(at)
        self._out.append(SetTimer(name, float(at)))

    def _soon(self, name: str, lo_hi: tuple[float, float]) -> None:
        if name not in self._timers:
            self._timer(name, self.now + float(self.rng.uniform(*lo_hi)))

    def _odometry(self) -> np.ndarray:
        return self._odo.copy()

    def _send(self, payload: bytes, prio: int = DATA, key: object = None, cancel=None) -> None:
        self.txq.put(payload, prio, key, self.phase, cancel)

    def _flush(self) -> None:
        for payload, phase in self.txq.pop_due(self.now):
            self._out.append(Transmit(0, payload))
            kind = ac.kind_of(payload)
            self.counters["tx_packets"] += 1
            self.counters["tx_bytes"] += len(payload)
            self.counters[f"tx_packets_{phase}"] += 1
            self.counters[f"tx_bytes_{phase}"] += len(payload)
            self.counters[f"tx_{kind}"] += 1
            if kind == "tab" and self.sharing is not None:
                try:
                    f = ac.decode(payload)
                    self._tab_seen[f.origin] = self.now
                except ac.PacketError:
                    pass
        if len(self.txq) and self._timers.get("tx") != float(self.txq.free_at):
            self._timer("tx", self.txq.free_at)  # (armed already: not again per message)

    def _in_roster(self, v: int) -> bool:
        """``v in self.roster`` in O(1) (a set rebuilt when the roster tuple changes)."""
        if self._rs_key is not self.roster:
            self._rs_key, self._rs = self.roster, frozenset(self.roster)
        return v in self._rs

    def _rate_ok(self, what: str) -> bool:
        if self.now - self._last.get(what, -1e18) < RATE[what]:
            return False
        self._last[what] = self.now
        return True

    def _set_phase(self, phase: str) -> None:
        if phase != self.phase:
            self.phase = phase
            self._publish()

    # ================================================================ status
    def status(self) -> wire.Status:
        sh, plan, ctx = self.sharing, self.plan, self.ctx
        digest = sh.digest if sh is not None and sh.digest else 0
        mine = plan is not None and self.vid in plan.ord_of
        return wire.Status(
            src=self.vid, t=self.now, phase=self.phase, epoch=self.epoch[0],
            coord=self.epoch[1],
            digest=f"{digest:08x}" if digest else "",
            ord=plan.ord_of[self.vid] if mine else None,
            slot=tuple(plan.slot[self.vid]) if mine else None,
            axis_deg=plan.axis_deg if plan is not None else None,
            members=tuple(plan.members) if plan is not None else tuple(self.roster),
            lost=tuple(sorted((set(self.ids) - set(self.roster))
                              | set(self.members.lost(self.roster, self.now)))),
            hampered=bool(ctx and ctx.hampered), escapes=ctx.escapes if ctx else 0,
            loops=ctx.loops if ctx else 0,
            counters={k: int(v) for k, v in sorted(self.counters.items())},
            note=self.note[:512])

    def _publish(self) -> None:
        self._out.append(Publish(self.status()))

    # ================================================================ lifecycle
    def _start(self) -> None:
        self.started = True
        self.members.grace(self.ids, self.now)
        self._begin_epoch((0, 0), self.ids)
        self._soon("hb", HB_SOON)
        self._timer("status", self.now + STATUS_S)

    def _begin_epoch(self, epoch: ac.Epoch, roster: Iterable[int]) -> None:
        self.driver.abort()
        self.epoch, self.roster = epoch, tuple(sorted(set(roster)))
        self.max_n = max(self.max_n, epoch[0])
        self.sharing = Sharing(epoch, self.roster, self.vid)
        self.plan = self.ctx = None
        self.outcome = None
        self._repairs.clear()
        self._repair_heap.clear()
        self._repair_mask = 0
        self._tab_seen.clear()
        self._tab_heard.clear()
        self._holders = set()
        self._joiners.clear()
        self.txq.clear(DATA)
        self._retx = SHARE_RETX
        self.members.grace(self.roster, self.now)
        self._odo[:] = 0.0
        self.counters["epochs"] += 1
        self._set_phase("scan")
        self.driver.run(scan(self.vid, set(self.ids), self._compass), self._scan_done, self.now)

    def _scan_done(self, res: ScanResult) -> None:
        self.last_scan = res
        self.counters["frames_ok"] += res.frames_ok
        self.counters["headings_missed"] += res.headings_missed
        rock = rocks.entries(res.obstacles) if self.sc.strategy.rocks == "share" else []
        own = self.sharing.set_own(res.entries() + rock)
        self._set_phase("share")
        self._timer("hb", min(self._timers.get("hb", 1e18), self.now + SHARE_HB_S))
        self._send_table(self.vid, own)
        self._timer("share", self.now + self._retx)
        self._soon("hbsoon", HB_SOON)
        self._check_agreement()

    def _send_table(self, origin: int, entries, repair: bool = False) -> None:
        t0 = self.now
        heard = self._tab_heard
        cancel = (lambda: heard.get(origin, -1.0) > t0) if repair else None
        for k, frag in enumerate(ac.encode_table(self.epoch, origin, entries,
                                                 self.sc.channel.max_packet_bytes)):
            self._send(frag, DATA, ("tab", origin, k), cancel)

    def _check_agreement(self) -> None:
        sh = self.sharing
        if sh is None or self.plan is not None or self.phase in ("lost", "rejoin"):
            return
        if sh.conflict():
            self._conflict()
        if sh.agreed():
            self._commit()

    def _commit(self) -> None:
        sh = self.sharing
        try:
            plan = make_plan(sh.tables, self.roster, self.epoch, sh.digest, self.sc, self.algo)
        except PluginError as e:  # a plugin broke its contract: the run's failure
            self._failed(str(e))
            return
        except Exception as e:  # a planning failure must not kill the vehicle
            self.counters["plan_errors"] += 1
            self.note = f"plan failed: {type(e).__name__}: {e}"[:200]
            self._set_phase("lost")
            return
        self.plan = self.plans[self.epoch] = plan
        self.counters["plans"] += 1
        self._soon("hbsoon", HB_SOON)
        if self.vid not in plan.ord_of:
            self.note = "unplaced: outside the planned component of the perception graph"
            self._set_phase("lost")
            return
        self._set_phase("plan")
        self.ctx = self._context(plan)
        self.driver.run(mission(self.ctx), self._mission_done, self.now)

    def adopt_plan(self, plan: EpochPlan, now: float, loop: str | None = None) -> list:
        """Skip scan and share and run ``plan`` (for benches and controller tests): the
        whole mission, or only the ``loop`` "adwcc" | "consensus" from the current spot."""
        self.now = max(self.now, float(now))
        self._out = []
        self.started = True
        self.epoch, self.roster, self.sharing = plan.epoch, tuple(plan.members), None
        self.plan = self.plans[plan.epoch] = plan
        self.members.grace(self.roster, self.now)
        self._odo[:] = 0.0
        self.ctx = self._context(plan)
        proc = mission(self.ctx) if loop is None else control_loop(self.ctx, loop)
        self.driver.run(proc, self._mission_done, self.now)
        self._flush()
        out, self._out = self._out, []
        return out

    def _context(self, plan: EpochPlan) -> MotionContext:
        return MotionContext(
            me=self.vid, plan=plan, sc=self.sc, algo=self.algo, compass=lambda: self._compass,
            position=lambda: np.asarray(plan.positions[self.vid]) + self._odo,
            set_phase=self._set_phase)

    def _failed(self, why: str) -> None:
        """A plugin failed (:mod:`shoal.plugins`): say so in phase "failed" (the launcher
        ends the run with it, naming this vehicle) and stay alive."""
        self.counters["plugin_errors"] += 1
        self.note = f"failed: {why}"[:300]
        self._set_phase("failed")

    def _mission_done(self, outcome: str) -> None:
        self.outcome = outcome
        if outcome == "failed":
            self._failed(self.ctx.failure)
            return
        if outcome == "gave_up":
            self.note = f"gave up after {self.ctx.loops} loops"
        self._set_phase("arrived")

    # ================================================================ sense
    def _on_sense(self, s: wire.Sense) -> None:
        if s.dst != self.vid:
            self.counters["sense_misaddressed"] += 1
            return
        self._compass = float(s.compass_deg)
        self._odo += np.asarray(s.odom, dtype=float)
        if self.started:
            self.driver.on_sense(s, self.now)

    # ================================================================ rx
    def _on_rx(self, rx: wire.Rx) -> None:
        if rx.dst not in (0, self.vid) or rx.src == self.vid or rx.src not in self._id_set:
            self.counters["rx_drop_address"] += 1
            return
        try:
            pkt = ac.decode(rx.payload)
        except ac.PacketError as e:
            self.counters[f"rx_drop_{e.reason}"] += 1
            return
        self.counters[_RX_COUNTER[type(pkt)]] += 1  # = f"rx_{ac.kind_of(rx.payload)}"
        self.members.heard(rx.src, self.now)
        if isinstance(pkt, ac.TabFragment):
            self._on_tab(pkt)
        elif isinstance(pkt, ac.Heartbeat):
            self._on_hb(rx.src, pkt)
        elif isinstance(pkt, ac.EpochAnnounce):
            self._on_epoch(pkt)
        elif isinstance(pkt, ac.Join):
            self._on_join(rx.src, pkt)

    def _on_tab(self, f: ac.TabFragment) -> None:
        if f.epoch != self.epoch or self.sharing is None:
            return
        self._tab_seen[f.origin] = self._tab_heard[f.origin] = self.now
        if self.sharing.add_fragment(f):
            self._soon("hbsoon", HB_SOON)
            self._check_agreement()

    def _on_hb(self, src: int, hb: ac.Heartbeat) -> None:
        self.max_n = max(self.max_n, hb.epoch[0])
        if hb.epoch == self.epoch:
            if not self._in_roster(src):
                if self._coordinating():
                    self._joiners.add(src)
                    self._soon("open", (OPEN_DELAY, OPEN_DELAY))
                return
            if hb.nroster != len(self.roster):
                self.counters["rx_drop_roster"] += 1
                return
            self.members.report(src, self.now, self.roster, hb.ages_arr, hb.age_bits)
            if self.sharing is not None:
                if hb.have[self.sharing.index[self.vid]]:
                    self._holders.add(src)
                self.sharing.on_heartbeat(src, hb)
                for origin in self.sharing.lacking(hb, self._repair_mask):
                    self._schedule_repair(origin)
                self._check_agreement()
        elif newer(hb.epoch, self.epoch):
            if self._rate_ok("join"):
                self._send_join(ac.JOIN_IN)
        elif self._in_roster(src) and self._announce is not None and self._rate_ok("announce"):
            self._send(self._announce, CONTROL, "epoch")

    # ================================================================ sharing upkeep
    def _schedule_repair(self, origin: int) -> None:
        """A peer lacks ``origin``'s table: answer after a jitter (the origin first, the
        others later, over a window growing with the swarm), unless someone else does."""
        if origin in self._repairs or self.now - self._tab_seen.get(origin, -1e18) \
                < REPAIR_HOLDOFF:
            return
        lo_hi = REPAIR_OWN if origin == self.vid else (
            REPAIR_BASE, REPAIR_BASE + REPAIR_PER_N * len(self.roster))
        due = self.now + float(self.rng.uniform(*lo_hi))
        self._repairs[origin] = (due, self.now)
        heapq.heappush(self._repair_heap, (due, origin))
        self._repair_mask |= 1 << self.sharing.index[origin]
        if due < self._timers.get("repair", float("inf")):  # else the armed one comes first
            self._timer("repair", due)

    def _do_repairs(self) -> None:
        heap = self._repair_heap
        while heap and heap[0][0] <= self.now + 1e-9:
            due, origin = heapq.heappop(heap)
            if self._repairs.get(origin, (None,))[0] != due:
                continue  # stale: answered or replaced
            _, asked = self._repairs.pop(origin)
            if self.sharing is not None and origin in self.sharing.index:
                self._repair_mask &= ~(1 << self.sharing.index[origin])
            if self._tab_heard.get(origin, -1.0) > asked:
                self.counters["repairs_suppressed"] += 1
            elif self.sharing is not None and origin in self.sharing.tables:
                self.counters["repairs_sent"] += 1
                self._send_table(origin, self.sharing.tables[origin], repair=True)
        while heap and self._repairs.get(heap[0][1], (None,))[0] != heap[0][0]:
            heapq.heappop(heap)
        if heap:
            self._timer("repair", heap[0][0])

    def _hb_gap(self) -> float:
        """Least spacing of two heartbeats: HB_DUTY airtimes of one (roster-sized), as the MAC
        counts airtime (a TDMA vehicle has one slot per frame)."""
        n = len(self.roster)
        if self._gap[0] != n:
            size = ac.hb_size(n, ac.best_age_bits(n, self.sc.channel.max_packet_bytes))
            self._gap = (n, HB_DUTY * GUARD * self.txq.cost(size))
        return self._gap[1]

    def _heartbeat(self) -> bytes:
        """The heartbeat to send; it carries the age buckets once per ``heartbeat_s`` (the
        extra heartbeats of the sharing phase are acknowledgements and do without)."""
        sh, n = self.sharing, len(self.roster)
        none = (False,) * n
        bits = 0
        if self.now - self._last_ages >= 0.9 * min(SHARE_HB_S, self.sc.strategy.heartbeat_s):
            bits = ac.best_age_bits(n, self.sc.channel.max_packet_bytes)
            self._last_ages = self.now
        return ac.encode_heartbeat(ac.Heartbeat(
            epoch=self.epoch, phase=self.phase, committed=self.plan is not None,
            digest=(sh.digest or 0) if sh else 0, nroster=n,
            have=sh.have_bits() if sh else none, agree=sh.agree_bits() if sh else none,
            ages=self.members.ages(self.roster, self.now, bits), age_bits=bits))

    # ================================================================ timers
    def _on_timer(self, name: str) -> None:
        at = self._timers.get(name)
        if at is None or self.now < at - 1e-9:
            return  # stale or early: the live deadline stays armed
        del self._timers[name]
        if name == "cmd":
            self.driver.on_deadline(self.now)
        elif name in ("hb", "hbsoon"):
            gap = self._hb_gap()
            if name == "hbsoon" and self.now < self._last_hb + gap:
                self._timer("hbsoon", self._last_hb + gap)  # too soon for the air: later
                return
            self._send(self._heartbeat(), CONTROL, "hb")
            self._last_hb = self.now
            if name == "hb":
                hb = self.sc.strategy.heartbeat_s
                if self.phase == "share":
                    hb = min(hb, SHARE_HB_S)
                self._timer("hb", self.now + max(hb, gap) * float(self.rng.uniform(0.9, 1.1)))
                self._check_lost()
        elif name == "status":
            self._publish()
            self._timer("status", self.now + STATUS_S)
        elif name == "share":
            self._retransmit_own()
        elif name == "repair":
            self._do_repairs()
        elif name == "open":
            if self._coordinating():
                self._open_epoch()
        elif name == "announce":
            if self._announce is not None and self.phase in ("scan", "share"):
                self._send(self._announce, CONTROL, "epoch")
        elif name == "join":
            if self.phase == "rejoin":
                self._send_join(ac.JOIN_IN)
                self._timer("join", self.now + self.sc.strategy.heartbeat_s)

    def _retransmit_own(self) -> None:
        sh = self.sharing
        if sh is None or self.vid not in sh.tables or sh.agreed():
            return
        self._retx = min(2 * self._retx, self.sc.strategy.heartbeat_s)
        self._timer("share", self.now + self._retx)
        if self._holders >= set(self.members.live(self.roster, self.now)) - {self.vid}:
            return  # everyone alive holds it: nothing to repeat
        self.counters["retransmits"] += 1
        self._send_table(self.vid, sh.tables[self.vid])
