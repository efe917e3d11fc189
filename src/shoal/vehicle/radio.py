"""The vehicle's own transmit queue: paced at the channel bitrate, prioritised, de-duplicated.

The modem model queues what it is given (and drops beyond ``channel.queue_limit``), so a
vehicle that handed over everything at once would lose control of its airtime.  Instead
packets wait here and one is released when the previous one's airtime is over
(``8 * bytes / bitrate``, plus ``GUARD`` of margin).  Control packets (heartbeats, epoch
announcements, joins) go before table fragments; a packet queued under a ``key`` replaces
the one queued under the same key (e.g. only the newest heartbeat is sent); a packet queued
with a ``cancel`` predicate is dropped unsent if the predicate holds when its turn comes
(a repair that someone else already sent).  A MAC (:mod:`shoal.vehicle.mac`) may hold the
head packet back until the moment it allows (a backoff, the vehicle's TDMA slot).
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from dataclasses import dataclass

from . import acoustic as ac
from . import hbtab
from .mac import NoMac
from .pace import FILL_LOOKAHEAD, fill_pick

GUARD = 1.05
CONTROL, DATA = 0, 1


@dataclass
class _Item:
    prio: int
    order: int
    key: object
    payload: bytes
    phase: str
    cancel: Callable[[], bool] | None = None
    #: ``build(n)``: the payload as it should go out now, at most ``n`` bytes, or None to
    #: send the queued one (a heartbeat says the state at sending, not at queueing)
    build: Callable[[int], bytes | None] | None = None


class TxQueue:
    """Items in a heap by (prio, order) with a key index, so a put, a replace and a pop are
    O(log n) (a 1000-vehicle swarm queues hundreds of repair fragments per vehicle)."""

    def __init__(self, bitrate_bps: float, mac=None, fill: bool = False, pair_max: int = 0):
        self.bitrate = float(bitrate_bps)
        self.mac = mac if mac is not None else NoMac()
        #: a packet that fits the rest of the MAC's slot may go ahead of a blocked head
        #: (``strategy.share_pace = "slot"``, :func:`shoal.vehicle.pace.fill_pick`)
        self.fill = bool(fill)
        #: > 0: a heartbeat and a table fragment go as one HBTAB packet of at most this
        #: many bytes when the MAC releases it (``strategy.hb_tab = "one"``, :meth:`_pair`)
        self.pair_max = int(pair_max)
        self.paired = 0
        self._heap: list[tuple[int, int, _Item]] = []
        self._live: dict[int, _Item] = {}  # order -> item still queued
        self._keyed: dict[object, _Item] = {}
        self._order = itertools.count()
        self.free_at = 0.0
        self.cancelled = 0

    def __len__(self) -> int:
        return len(self._live)

    def airtime(self, nbytes: int) -> float:
        return 8.0 * nbytes / self.bitrate

    def cost(self, nbytes: int) -> float:
        """Mean medium time a packet of ``nbytes`` takes under the MAC (its airtime without)."""
        return self.mac.cost(self.airtime(nbytes))

    def put(self, payload: bytes, prio: int = DATA, key: object = None, phase: str = "",
            cancel: Callable[[], bool] | None = None,
            build: Callable[[int], bytes | None] | None = None) -> None:
        if key is not None:
            it = self._keyed.get(key)
            if it is not None:  # replaced in place: keeps its turn
                it.payload, it.phase, it.build = payload, phase, build
                it.cancel = cancel if it.cancel is not None else None
                return
        it = _Item(prio, next(self._order), key, bytes(payload), phase, cancel, build)
        self._live[it.order] = it
        if key is not None:
            self._keyed[key] = it
        heapq.heappush(self._heap, (it.prio, it.order, it))

    def has(self, key: object) -> bool:
        return key in self._keyed

    def _drop(self, it: _Item) -> None:
        del self._live[it.order]
        if it.key is not None and self._keyed.get(it.key) is it:
            del self._keyed[it.key]

    def clear(self, prio: int | None = None) -> None:
        for it in [it for it in self._live.values() if prio is None or it.prio == prio]:
            self._drop(it)
        self._heap = [e for e in self._heap if e[1] in self._live]
        heapq.heapify(self._heap)

    def pop_due(self, now: float) -> list[tuple[bytes, str]]:
        """Packets whose turn has come by ``now`` (at most one per elapsed airtime)."""
        out = []
        while self._live and self.free_at <= now + 1e-9:
            _, order, it = self._heap[0]
            if self._live.get(order) is not it:
                heapq.heappop(self._heap)
                continue  # cleared
            at = self.mac.release_at(now, self.airtime(len(it.payload)))
            if at > now + 1e-9:
                alt = fill_pick(self._heap, self._live, now, self.mac, self.airtime) \
                    if self.fill else None
                if alt is None:
                    self.free_at = at  # the MAC's moment: the vehicle's tx timer wakes it
                    break
                it = alt  # fits the rest of the slot: goes ahead (left in the heap, stale)
            else:
                heapq.heappop(self._heap)
            self._drop(it)
            if it.cancel is not None and it.cancel():
                self.cancelled += 1
                continue
            payload = self._fresh(it, len(it.payload)) or it.payload
            mate = self._pair(it, now) if self.pair_max else None
            if mate is not None:
                self._drop(mate[0])  # left in the heap, stale
                payload = mate[1]
                self.paired += 1
            self.free_at = max(now, self.free_at) + GUARD * self.airtime(len(payload))
            self.mac.sent(now, self.airtime(len(payload)))
            out.append((payload, it.phase))
        return out

    @staticmethod
    def _fresh(it: _Item, limit: int) -> bytes | None:
        """The item's payload built now (its ``build``), if it has one within ``limit``."""
        if it.build is None:
            return None
        fresh = it.build(limit)
        return fresh if fresh is not None and len(fresh) <= limit else None

    def _pair(self, it: _Item, now: float) -> tuple[_Item, bytes] | None:
        """A queued mate for ``it`` and their HBTAB packet (:func:`shoal.vehicle.hbtab.
        combine`), if the MAC releases it now: for a heartbeat the first of the next
        ``FILL_LOOKAHEAD`` queued table fragments that fits beside it, for a fragment the
        queued heartbeat.  A repair whose ``cancel`` holds is no mate (it is dropped at its
        turn)."""
        kind = it.payload[0] & 0x0F
        if kind == ac.HB:
            mates = [m for _, o, m in heapq.nsmallest(FILL_LOOKAHEAD + 1, self._heap)
                     if self._live.get(o) is m and m is not it
                     and m.payload[0] & 0x0F == ac.TAB]
        elif kind == ac.TAB:
            hb = self._keyed.get("hb")
            mates = [hb] if hb is not None and hb.payload[0] & 0x0F == ac.HB else []
        else:
            return None
        for m in mates:
            if m.cancel is not None and m.cancel():
                continue
            hb_it, fr_it = (it, m) if kind == ac.HB else (m, it)
            room = self.pair_max - len(fr_it.payload) + hbtab.HBTAB_SAVING
            hb = self._fresh(hb_it, room) or hb_it.payload
            if len(hb) > room or hb[1:5] != fr_it.payload[1:5]:
                continue
            out = hbtab.combine(hb, fr_it.payload)
            if self.mac.release_at(now, self.airtime(len(out))) <= now + 1e-9:
                return m, out
        return None
