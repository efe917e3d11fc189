"""The vehicle's own transmit queue: paced at the channel bitrate, prioritised, de-duplicated.

The modem model queues what it is given (and drops beyond ``channel.queue_limit``), so a
vehicle that handed over everything at once would lose control of its airtime.  Instead
packets wait here and one is released when the previous one's airtime is over
(``8 * bytes / bitrate``, plus ``GUARD`` of margin).  Control packets (heartbeats, epoch
announcements, joins) go before table fragments; a packet queued under a ``key`` replaces
the one queued under the same key (e.g. only the newest heartbeat is sent); a packet queued
with a ``cancel`` predicate is dropped unsent if the predicate holds when its turn comes
(a repair that someone else already sent).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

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


class TxQueue:
    def __init__(self, bitrate_bps: float):
        self.bitrate = float(bitrate_bps)
        self._items: list[_Item] = []
        self._order = itertools.count()
        self.free_at = 0.0
        self.cancelled = 0

    def __len__(self) -> int:
        return len(self._items)

    def airtime(self, nbytes: int) -> float:
        return 8.0 * nbytes / self.bitrate

    def put(self, payload: bytes, prio: int = DATA, key: object = None, phase: str = "",
            cancel: Callable[[], bool] | None = None) -> None:
        if key is not None:
            for it in self._items:
                if it.key == key:
                    it.payload, it.phase = payload, phase
                    it.cancel = cancel if it.cancel is not None else None
                    return
        self._items.append(_Item(prio, next(self._order), key, bytes(payload), phase, cancel))

    def has(self, key: object) -> bool:
        return any(it.key == key for it in self._items)

    def clear(self, prio: int | None = None) -> None:
        self._items = [it for it in self._items if prio is not None and it.prio != prio]

    def pop_due(self, now: float) -> list[tuple[bytes, str]]:
        """Packets whose turn has come by ``now`` (at most one per elapsed airtime)."""
        out = []
        while self._items and self.free_at <= now + 1e-9:
            it = min(self._items, key=lambda i: (i.prio, i.order))
            self._items.remove(it)
            if it.cancel is not None and it.cancel():
                self.cancelled += 1
                continue
            self.free_at = max(now, self.free_at) + GUARD * self.airtime(len(it.payload))
            out.append((it.payload, it.phase))
        return out
