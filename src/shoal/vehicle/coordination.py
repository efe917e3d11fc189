"""The epoch protocol of one vehicle: adopting a newer epoch, being left out, joining,
conflicts, and the coordinator opening a new epoch (docs/protocol.md "Epochs").

The coordinator is the lowest live member of the roster (:meth:`Membership.coordinator`).
It opens epoch ``(max n + 1, itself)`` with the live members and the vehicles that asked to
join, ``OPEN_DELAY`` after the first reason (a lost member, a joiner, a digest conflict), so
several reasons make one epoch.  Announcements are relayed once by every member (multi-hop
rosters); joins are relayed up to ``MAX_JOIN_HOPS``.  The vehicle changes epoch through the
two callbacks (``begin(epoch, roster)``, ``exclude(epoch, roster)``); this class owns the
timers ``open``, ``announce`` and ``join``.
"""

from __future__ import annotations

from collections.abc import Callable

from shoal.scenario import Scenario

from . import acoustic as ac
from .membership import Membership, newer
from .port import Port
from .radio import CONTROL

#: s: the coordinator collects joiners this long before opening an epoch
OPEN_DELAY = 2.0
MAX_JOIN_HOPS = 3
RATE = {"join": 5.0, "announce": 3.0}  # s: least spacing of unsolicited joins / announces


class Epochs:
    def __init__(self, port: Port, sc: Scenario, members: Membership, ids: tuple[int, ...],
                 begin: Callable, exclude: Callable):
        self.p, self.sc, self.members, self.ids = port, sc, members, ids
        self._begin, self._exclude = begin, exclude
        self.max_n = 0
        self.joiners: set[int] = set()
        self._seen_joins: set[tuple[int, int]] = set()
        self._announce: bytes | None = None
        self._last: dict[str, float] = {}

    def timers(self) -> dict:
        return {"open": self._on_open, "announce": self._on_announce, "join": self._on_join_t}

    def saw(self, epoch: ac.Epoch) -> None:
        self.max_n = max(self.max_n, epoch[0])

    def _rate_ok(self, what: str) -> bool:
        if self.p.now - self._last.get(what, -1e18) < RATE[what]:
            return False
        self._last[what] = self.p.now
        return True

    # ------------------------------------------------------------------ inputs
    def on_announce(self, a: ac.EpochAnnounce) -> None:
        self.saw(a.epoch)
        if not newer(a.epoch, self.p.epoch):
            return
        self._announce = ac.encode_epoch(a.epoch, a.roster)
        if self.p.vid in a.roster:
            self.p.send(self._announce, CONTROL, "epoch")  # relay once: multi-hop rosters
            self._begin(a.epoch, a.roster)
        else:
            self._exclude(a.epoch, a.roster)

    def on_outsider(self, src: int) -> None:
        """A heartbeat of this epoch from a vehicle outside the roster: let it in."""
        if self.coordinating():
            self.joiners.add(src)
            self.p.soon("open", (OPEN_DELAY, OPEN_DELAY))

    def on_other_epoch(self, src: int, epoch: ac.Epoch) -> None:
        """A heartbeat of another epoch: ask to join a newer one, re-announce ours to a
        member still in an older one."""
        if newer(epoch, self.p.epoch):
            if self._rate_ok("join"):
                self.send_join(ac.JOIN_IN)
        elif self.p.in_roster(src) and self._announce is not None and self._rate_ok("announce"):
            self.p.send(self._announce, CONTROL, "epoch")

    def send_join(self, reason: int) -> None:
        nonce = int(self.p.rng.integers(0, 0x10000))
        j = ac.Join(self.p.epoch, self.p.vid, reason, 0, nonce)
        self._seen_joins.add((self.p.vid, nonce))
        self.p.send(ac.encode_join(j), CONTROL, ("join", reason))

    def on_join(self, j: ac.Join) -> None:
        p = self.p
        if j.joiner == p.vid or (j.joiner, j.nonce) in self._seen_joins \
                or j.joiner not in self.ids:
            return
        self._seen_joins.add((j.joiner, j.nonce))
        self.members.heard(j.joiner, p.now)
        if self.coordinating():
            if j.joiner not in p.roster or (j.reason == ac.JOIN_CONFLICT and j.epoch == p.epoch):
                self.joiners.add(j.joiner)
                p.soon("open", (OPEN_DELAY, OPEN_DELAY))
            elif newer(p.epoch, j.epoch) and self._announce is not None:
                p.send(self._announce, CONTROL, "epoch")
        elif j.hops < MAX_JOIN_HOPS and p.vid in p.roster:
            relay = ac.Join(j.epoch, j.joiner, j.reason, j.hops + 1, j.nonce)
            p.send(ac.encode_join(relay), CONTROL, ("join-relay", j.joiner))

    def left_out(self) -> None:
        """Just excluded from a roster: ask to rejoin, and again every heartbeat period."""
        self.send_join(ac.JOIN_IN)
        self.p.timer("join", self.p.now + self.sc.strategy.heartbeat_s)

    # ------------------------------------------------------------------ epochs
    def coordinating(self) -> bool:
        p = self.p
        return p.vid in p.roster and p.phase != "rejoin" and \
            self.members.coordinator(p.roster, p.now) == p.vid

    def conflict(self) -> None:
        """The tables' digests disagree: a new epoch (the coordinator) or ask for one."""
        self.p.counters["conflicts"] += 1
        if self.coordinating():
            self.joiners.add(self.p.vid)
            self.p.soon("open", (OPEN_DELAY, OPEN_DELAY))
        elif self._rate_ok("join"):
            self.send_join(ac.JOIN_CONFLICT)

    def ask_replan(self) -> None:
        """A member's slot is blocked (:mod:`.blocked`): a new epoch, as for a conflict (the
        coordinator opens it; the others ask with a conflict join of this epoch)."""
        self.p.counters["replans_asked"] += 1
        if self.coordinating():
            self.joiners.add(self.p.vid)
            self.p.soon("open", (OPEN_DELAY, OPEN_DELAY))
        else:
            self.send_join(ac.JOIN_CONFLICT)

    def check_lost(self) -> None:
        p = self.p
        if p.phase == "rejoin":
            return
        if self.members.lost(p.roster, p.now) and self.coordinating():
            p.soon("open", (OPEN_DELAY, OPEN_DELAY))

    def _open_epoch(self) -> None:
        """Coordinator: announce epoch (max n + 1, me) with the live members and joiners."""
        p = self.p
        roster = sorted(set(self.members.live(p.roster, p.now)) | self.joiners | {p.vid})
        epoch = (self.max_n + 1, p.vid)
        self._announce = ac.encode_epoch(epoch, roster)
        p.send(self._announce, CONTROL, "epoch")
        p.counters["epochs_opened"] += 1
        p.timer("announce", p.now + float(p.rng.uniform(2.0, 4.0)))
        self._begin(epoch, roster)

    # ------------------------------------------------------------------ timers
    def _on_open(self) -> None:
        if self.coordinating():
            self._open_epoch()

    def _on_announce(self) -> None:
        if self._announce is not None and self.p.phase in ("scan", "share"):
            self.p.send(self._announce, CONTROL, "epoch")

    def _on_join_t(self) -> None:
        if self.p.phase == "rejoin":
            self.send_join(ac.JOIN_IN)
            self.p.timer("join", self.p.now + self.sc.strategy.heartbeat_s)
