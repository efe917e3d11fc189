"""The sharing protocol of one vehicle: its own table out, the others' in, and repairs
(docs/protocol.md "Sharing" and "Repairs").

A vehicle sends its table as fragments once its scan is done and re-sends it with a
doubling back-off while a live member does not hold it; a heartbeat that shows a peer
lacking a table schedules a repair after a jitter (the table's origin first, others over a
window growing with the swarm), cancelled when someone else sends it first.  Agreement
itself (digests, vouching) is :class:`shoal.vehicle.share.Sharing`'s; this class is its
upkeep.  It owns the timers ``share`` and ``repair``.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable

from shoal.scenario import Scenario

from . import acoustic as ac
from . import hbtab, pace
from .port import Port
from .radio import DATA
from .share import Sharing

REPAIR_OWN = (0.2, 1.0)  # s: jitter before an origin re-sends its own table on request
REPAIR_BASE, REPAIR_PER_N = 1.0, 0.1  # s: others wait U(base, base + per_n * N)
REPAIR_HOLDOFF = 1.5  # s: requests for a table just (re)sent are stale heartbeats
SHARE_RETX = 3.0  # s: first retransmission of the own table, doubled up to heartbeat_s


class TableSharing:
    """Sharing upkeep for one epoch at a time (see the module docstring)."""

    def __init__(self, port: Port, sc: Scenario, live: Callable[[], list[int]]):
        self.p, self.sc, self.live = port, sc, live  # live(): the live roster members
        self.sharing: Sharing | None = None
        self._repairs: dict[int, tuple[float, float]] = {}
        self._repair_heap: list[tuple[float, int]] = []  # (due, origin), stale ones skipped
        self._repair_mask = 0  # the origins in _repairs, as a bit set over the roster
        self._tab_seen: dict[int, float] = {}  # last fragment of an origin heard or sent
        self._tab_heard: dict[int, float] = {}  # last fragment of an origin heard
        self._holders: set[int] = set()  # members whose heartbeat shows they hold my table
        self._retx = SHARE_RETX

    def timers(self) -> dict:
        return {"share": self._retransmit_own, "repair": self._do_repairs}

    # ------------------------------------------------------------------ lifecycle
    def begin(self) -> None:
        """A new epoch (the port's ``epoch`` and ``roster``): empty tables."""
        p = self.p
        self.sharing = Sharing(p.epoch, p.roster, p.vid)
        self._repairs.clear()
        self._repair_heap.clear()
        self._repair_mask = 0
        self._tab_seen.clear()
        self._tab_heard.clear()
        self._holders = set()

    def reset_backoff(self) -> None:
        self._retx = SHARE_RETX

    def drop(self) -> None:
        """No epoch to share in (left out of a roster, or a plan adopted directly)."""
        self.sharing = None

    def set_own(self, entries) -> tuple:
        """The scan is done: ``entries`` is this vehicle's table (canonical order)."""
        return self.sharing.set_own(entries)

    def send_own(self, own) -> None:
        """Send the own table and arm its retransmission."""
        self.send_table(self.p.vid, own)
        self.p.timer("share", self.p.now + self._retx)

    def send_table(self, origin: int, entries, repair: bool = False) -> None:
        t0 = self.p.now
        heard = self._tab_heard
        cancel = (lambda: heard.get(origin, -1.0) > t0) if repair else None
        size = pace.frag_bytes(self.sc, self.p.txq.mac, len(self.p.roster), len(entries))
        for k, frag in enumerate(ac.encode_table(self.p.epoch, origin, entries, size)):
            self.p.send(frag, DATA, ("tab", origin, k), cancel)

    def sent(self, payload: bytes) -> None:
        """A table fragment left the modem (it counts as heard for the repair hold-off)."""
        if self.sharing is not None:
            try:
                pkt = hbtab.decode(payload)
                self._tab_seen[(pkt.frag if isinstance(pkt, hbtab.HbTab) else pkt).origin] = \
                    self.p.now
            except ac.PacketError:
                pass

    # ------------------------------------------------------------------ inputs
    def on_fragment(self, f: ac.TabFragment) -> bool:
        """A fragment heard; True when it completed a table (agreement may have changed)."""
        if f.epoch != self.p.epoch or self.sharing is None:
            return False
        self._tab_seen[f.origin] = self._tab_heard[f.origin] = self.p.now
        return self.sharing.add_fragment(f)

    def on_heartbeat(self, src: int, hb: ac.Heartbeat) -> None:
        """A roster member's heartbeat of this epoch: what it holds and agrees to."""
        sh = self.sharing
        if hb.have[sh.index[self.p.vid]]:
            self._holders.add(src)
        sh.on_heartbeat(src, hb)
        for origin in sh.lacking(hb, self._repair_mask):
            self._schedule_repair(origin)

    # ------------------------------------------------------------------ repairs
    def _schedule_repair(self, origin: int) -> None:
        """A peer lacks ``origin``'s table: answer after a jitter (the origin first, the
        others later, over a window growing with the swarm), unless someone else does."""
        p = self.p
        if origin in self._repairs or p.now - self._tab_seen.get(origin, -1e18) \
                < REPAIR_HOLDOFF:
            return
        lo_hi = REPAIR_OWN if origin == p.vid else (
            REPAIR_BASE, REPAIR_BASE + REPAIR_PER_N * len(p.roster))
        due = p.now + float(p.rng.uniform(*lo_hi))
        self._repairs[origin] = (due, p.now)
        heapq.heappush(self._repair_heap, (due, origin))
        self._repair_mask |= 1 << self.sharing.index[origin]
        if due < p.timers.get("repair", float("inf")):  # else the armed one comes first
            p.timer("repair", due)

    def _do_repairs(self) -> None:
        p, heap = self.p, self._repair_heap
        while heap and heap[0][0] <= p.now + 1e-9:
            due, origin = heapq.heappop(heap)
            if self._repairs.get(origin, (None,))[0] != due:
                continue  # stale: answered or replaced
            _, asked = self._repairs.pop(origin)
            if self.sharing is not None and origin in self.sharing.index:
                self._repair_mask &= ~(1 << self.sharing.index[origin])
            if self._tab_heard.get(origin, -1.0) > asked:
                p.counters["repairs_suppressed"] += 1
            elif self.sharing is not None and origin in self.sharing.tables:
                p.counters["repairs_sent"] += 1
                self.send_table(origin, self.sharing.tables[origin], repair=True)
        while heap and self._repairs.get(heap[0][1], (None,))[0] != heap[0][0]:
            heapq.heappop(heap)
        if heap:
            p.timer("repair", heap[0][0])

    def _retransmit_own(self) -> None:
        p, sh = self.p, self.sharing
        if sh is None or p.vid not in sh.tables or sh.agreed():
            return
        self._retx = min(2 * self._retx, self.sc.strategy.heartbeat_s)
        p.timer("share", p.now + self._retx)
        if self._holders >= set(self.live()) - {p.vid}:
            return  # everyone alive holds it: nothing to repeat
        p.counters["retransmits"] += 1
        self.send_table(p.vid, sh.tables[p.vid])
