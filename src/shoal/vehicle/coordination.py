"""Epoch changes of :class:`shoal.vehicle.machine.Vehicle`: adopting, being left out,
joining, conflicts, and the coordinator opening a new epoch (docs/protocol.md "Epochs").

A mixin: it uses the machine's plumbing (``_send``, ``_timer``, ``_soon``, ``_rate_ok``,
``_begin_epoch``, ``_set_phase``) and state (``epoch``, ``roster``, ``members``, ...).
"""

from __future__ import annotations

from . import acoustic as ac
from .membership import newer
from .radio import CONTROL, DATA

#: s: the coordinator collects joiners this long before opening an epoch
OPEN_DELAY = 2.0
MAX_JOIN_HOPS = 3


class Coordination:
    def _on_epoch(self, a: ac.EpochAnnounce) -> None:
        self.max_n = max(self.max_n, a.epoch[0])
        if not newer(a.epoch, self.epoch):
            return
        self._announce = ac.encode_epoch(a.epoch, a.roster)
        if self.vid in a.roster:
            self._send(self._announce, CONTROL, "epoch")  # relay once: multi-hop rosters
            self._begin_epoch(a.epoch, a.roster)
        else:
            self._exclude(a.epoch, a.roster)

    def _exclude(self, epoch: ac.Epoch, roster) -> None:
        """Left out of a newer epoch (declared lost): stop and ask to rejoin."""
        self.driver.abort()
        self.epoch, self.roster = epoch, tuple(sorted(roster))
        self.sharing = self.plan = self.ctx = None
        self.txq.clear(DATA)
        self._set_phase("rejoin")
        self._send_join(ac.JOIN_IN)
        self._timer("join", self.now + self.sc.strategy.heartbeat_s)

    def _send_join(self, reason: int) -> None:
        nonce = int(self.rng.integers(0, 0x10000))
        j = ac.Join(self.epoch, self.vid, reason, 0, nonce)
        self._seen_joins.add((self.vid, nonce))
        self._send(ac.encode_join(j), CONTROL, ("join", reason))

    def _on_join(self, src: int, j: ac.Join) -> None:
        if j.joiner == self.vid or (j.joiner, j.nonce) in self._seen_joins \
                or j.joiner not in self.ids:
            return
        self._seen_joins.add((j.joiner, j.nonce))
        self.members.heard(j.joiner, self.now)
        if self._coordinating():
            if j.joiner not in self.roster or (j.reason == ac.JOIN_CONFLICT
                                               and j.epoch == self.epoch):
                self._joiners.add(j.joiner)
                self._soon("open", (OPEN_DELAY, OPEN_DELAY))
            elif newer(self.epoch, j.epoch) and self._announce is not None:
                self._send(self._announce, CONTROL, "epoch")
        elif j.hops < MAX_JOIN_HOPS and self.vid in self.roster:
            relay = ac.Join(j.epoch, j.joiner, j.reason, j.hops + 1, j.nonce)
            self._send(ac.encode_join(relay), CONTROL, ("join-relay", j.joiner))

    # ================================================================ epochs
    def _coordinating(self) -> bool:
        return self.vid in self.roster and self.phase != "rejoin" and \
            self.members.coordinator(self.roster, self.now) == self.vid

    def _conflict(self) -> None:
        self.counters["conflicts"] += 1
        if self._coordinating():
            self._joiners.add(self.vid)
            self._soon("open", (OPEN_DELAY, OPEN_DELAY))
        elif self._rate_ok("join"):
            self._send_join(ac.JOIN_CONFLICT)

    def _open_epoch(self) -> None:
        """Coordinator: announce epoch (max n + 1, me) with the live members and joiners."""
        roster = sorted(set(self.members.live(self.roster, self.now)) | self._joiners
                        | {self.vid})
        epoch = (self.max_n + 1, self.vid)
        self._announce = ac.encode_epoch(epoch, roster)
        self._send(self._announce, CONTROL, "epoch")
        self.counters["epochs_opened"] += 1
        self._timer("announce", self.now + float(self.rng.uniform(2.0, 4.0)))
        self._begin_epoch(epoch, roster)

    def _check_lost(self) -> None:
        if self.phase == "rejoin":
            return
        lost = self.members.lost(self.roster, self.now)
        if lost and self._coordinating():
            self._soon("open", (OPEN_DELAY, OPEN_DELAY))
