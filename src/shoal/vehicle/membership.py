"""Who is alive, who coordinates, which epoch is newer (heartbeats, loss, rejoin).

A vehicle learns that a peer is gone only from the channel: its packets stop arriving.
Each vehicle keeps, for every member ``v``, an upper bound on the age of the freshest
evidence that ``v`` was alive: ``now - last packet heard from v`` (direct), or, from a
heartbeat of ``k`` heard at ``t`` reporting ``v`` in age bucket ``b``, ``(b + 1) * res +
(now - t)`` (``res = lost_after_s / 2**age_bits``).  It advertises its own bounds in its
heartbeats, so liveness travels any number of hops: a vehicle out of acoustic range of a
peer still sees it alive through the chain between them.  Every hop can only *add* age
(buckets round up, time passes), so a dead vehicle cannot be kept alive by a cycle of
reports; it is declared lost (bound >= ``lost_after_s``) after at most ``lost_after_s``
plus one bucket per hop.

Roster changes are never decided by everybody: the *coordinator* - the lowest live member
of the current epoch in this vehicle's view - opens a new epoch ``(n + 1, coordinator)``
with its roster.  Epochs are ordered by number, then by the lower coordinator id, so two
coordinators that both act (a partition) produce distinct, ordered epochs.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from .acoustic import Epoch


def epoch_key(e: Epoch) -> tuple[int, int]:
    """Sort key: a larger key is a newer epoch (number first, then the lower coordinator)."""
    return (e[0], -e[1])


def newer(a: Epoch, b: Epoch) -> bool:
    """Is epoch ``a`` newer than ``b``?"""
    return epoch_key(a) > epoch_key(b)


class Membership:
    """Liveness bookkeeping of one vehicle (times are sim seconds)."""

    def __init__(self, me: int, lost_after_s: float):
        self.me = me
        self.lost_after_s = float(lost_after_s)
        self.last_heard: dict[int, float] = {}
        self._reports: dict[int, tuple[float, dict[int, float]]] = {}

    def heard(self, src: int, now: float) -> None:
        if src != self.me:
            self.last_heard[src] = max(now, self.last_heard.get(src, now))

    def report(self, src: int, now: float, roster: Sequence[int], ages: Sequence[int],
               age_bits: int) -> None:
        """``src``'s heartbeat: its age bucket of every roster member."""
        if not age_bits or src == self.me:
            return
        res, top = self.lost_after_s / 2 ** age_bits, 2 ** age_bits - 1
        self._reports[src] = (now, {v: (b + 1) * res for v, b in zip(roster, ages, strict=True)
                                    if b < top and v != src})

    def grace(self, members: Iterable[int], now: float) -> None:
        """Give every member a full ``lost_after_s`` from ``now`` (a new epoch starts)."""
        for v in members:
            self.last_heard[v] = max(now, self.last_heard.get(v, now))

    def age(self, v: int, now: float) -> float:
        """Upper bound on the age of the freshest evidence that ``v`` is alive (inf: none)."""
        if v == self.me:
            return 0.0
        t = self.last_heard.get(v)
        best = now - t if t is not None else math.inf
        for t_rep, ages in self._reports.values():
            ub = ages.get(v)
            if ub is not None:
                best = min(best, ub + now - t_rep)
        return best

    def direct(self, v: int, now: float, window: float) -> bool:
        t = self.last_heard.get(v)
        return v == self.me or (t is not None and now - t <= window)

    def alive(self, v: int, now: float) -> bool:
        return self.age(v, now) < self.lost_after_s

    def ages(self, roster: Sequence[int], now: float, age_bits: int) -> tuple[int, ...]:
        """Age buckets to advertise (rounded down; the receiver adds one bucket)."""
        if not age_bits:
            return ()
        res, top = self.lost_after_s / 2 ** age_bits, 2 ** age_bits - 1
        return tuple(min(top, int(self.age(v, now) // res)) if self.age(v, now) < math.inf
                     else top for v in roster)

    def live(self, roster: Iterable[int], now: float) -> list[int]:
        return sorted(v for v in roster if self.alive(v, now))

    def lost(self, roster: Iterable[int], now: float) -> list[int]:
        return sorted(v for v in roster if not self.alive(v, now))

    def coordinator(self, roster: Iterable[int], now: float) -> int | None:
        """Lowest live member of ``roster`` (this vehicle counts as live), None if empty."""
        live = self.live(roster, now)
        return live[0] if live else None
