"""Who is alive, who coordinates, which epoch is newer (heartbeats, loss, rejoin).

A vehicle learns that a peer is gone only from the channel: its packets stop arriving.
Liveness is *direct* (a packet from ``v`` heard within ``lost_after_s``) or *reported* (a
heartbeat heard within ``lost_after_s`` whose ``alive`` bitmap says its sender heard ``v``
directly within half that), so a vehicle out of direct acoustic range of a peer still
sees it alive through a common neighbour.  A dead vehicle is declared lost by everyone at
most ``1.5 * lost_after_s`` after its last packet.

Roster changes are never decided by everybody: the *coordinator* - the lowest live member
of the current epoch in this vehicle's view - opens a new epoch ``(n + 1, coordinator)``
with its roster.  Epochs are ordered by number, then by the lower coordinator id, so two
coordinators that both act (a partition) produce distinct, ordered epochs.
"""

from __future__ import annotations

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
        self._reports: dict[int, tuple[float, frozenset[int]]] = {}

    def heard(self, src: int, now: float) -> None:
        if src != self.me:
            self.last_heard[src] = max(now, self.last_heard.get(src, now))

    def report(self, src: int, now: float, roster: Sequence[int], alive: Sequence[bool]) -> None:
        """``src``'s heartbeat says which roster members it heard directly, recently."""
        self._reports[src] = (now, frozenset(v for v, f in zip(roster, alive, strict=True) if f))

    def grace(self, members: Iterable[int], now: float) -> None:
        """Give every member a full ``lost_after_s`` from ``now`` (a new epoch starts)."""
        for v in members:
            self.last_heard[v] = max(now, self.last_heard.get(v, now))

    def direct(self, v: int, now: float, window: float) -> bool:
        t = self.last_heard.get(v)
        return v == self.me or (t is not None and now - t <= window)

    def alive(self, v: int, now: float) -> bool:
        if self.direct(v, now, self.lost_after_s):
            return True
        return any(now - t <= self.lost_after_s and v in seen and src != v
                   for src, (t, seen) in self._reports.items()
                   if self.direct(src, now, self.lost_after_s))

    def alive_bits(self, roster: Sequence[int], now: float) -> tuple[bool, ...]:
        """For heartbeats: roster members heard directly within ``lost_after_s / 2``."""
        return tuple(self.direct(v, now, 0.5 * self.lost_after_s) for v in roster)

    def live(self, roster: Iterable[int], now: float) -> list[int]:
        return sorted(v for v in roster if self.alive(v, now))

    def lost(self, roster: Iterable[int], now: float) -> list[int]:
        return sorted(v for v in roster if not self.alive(v, now))

    def coordinator(self, roster: Iterable[int], now: float) -> int | None:
        """Lowest live member of ``roster`` (this vehicle counts as live), None if empty."""
        live = self.live(roster, now)
        return live[0] if live else None
