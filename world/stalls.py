"""Slow vehicles and hung ones, as the world's loop tells them apart (docs/sync.md "Hangs").

A vehicle the barrier waits for is *stalled* - no longer waited for, shown, counted - when
it has been silent (no Ack and no ``Busy``) for ``run.stall_grace_s`` of wall time, or has
kept the world waiting for one answer for ``run.busy_limit_s`` although it says it is busy
(:meth:`shoal.world.barrier.Peer.overdue`).  While the clock stands for vehicles that say
they are busy, the world tells the launcher so (``Waiting``), whose watchdog would
otherwise take a clock that does not advance for a hung world.  A mixin of
:class:`shoal.world.loop.Loop` (its barrier, bus, scenario, clock, tally and event).
"""

from __future__ import annotations

import sys

from shoal import keys, wire
from shoal.world import barrier

#: wall seconds between two ``Waiting`` messages while the barrier holds the clock
WAITING_EVERY_S = 1.0


class StallWatch:
    """The stall rules of :class:`shoal.world.loop.Loop` (module doc)."""

    _told_waiting = -1e9  # wall time of the last Waiting

    def check_stalls(self, who: list[int], waited: float) -> None:
        """A vehicle that keeps the world waiting is declared stalled (shown, counted, no
        longer waited for) when it has been *silent* - no Ack and no Busy - for
        ``run.stall_grace_s`` of wall time, or has kept the world waiting for one answer
        for ``run.busy_limit_s`` while saying it is busy (a loop that never ends)."""
        run = self.scenario.run
        for vid in who:
            p = self.barrier.peers[vid]
            why = p.overdue(waited, run.stall_grace_s, run.busy_limit_s)
            if why is not None:
                self.barrier.set_state(vid, barrier.STALLED)
                self._stalled(vid, p.waited, why)
        for p in self.barrier.peers.values():
            if p.vid not in who:
                p.heard()

    def tell_waiting(self, who: list[int]) -> None:
        """At most once a wall second while the clock stands: which of the vehicles it
        waits for say they are busy (the launcher's watchdog reads it, docs/sync.md)."""
        now = self.clock()
        if now - self._told_waiting < WAITING_EVERY_S:
            return
        self._told_waiting = now
        peers = self.barrier.peers
        busy = tuple(v for v in who if peers[v].state == barrier.SYNC
                     and peers[v].silent <= self.scenario.run.stall_grace_s)
        if busy:
            self.bus.publish(keys.waiting(self.run), wire.Waiting(
                t=float(self.world.t), step=int(self.world.steps), busy=busy), sync=True)

    def _stalled(self, vid: int, waited: float, why: str) -> None:
        """Vehicle ``vid`` is no longer waited for: in world.json, an Event, a stderr line."""
        self.n.stalled.append({"vehicle": vid, "t": float(self.world.t), "waited_s": waited,
                               "why": why})
        self.event("stalled", {"vehicle": vid, "waited_s": round(waited, 3)})
        print(f"shoal world: vehicle {vid} stalled ({why}; {waited:.1f} s of wall time in "
              f"all, at t={self.world.t:.2f}); going on without it", file=sys.stderr, flush=True)
