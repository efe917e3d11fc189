"""Membership and heartbeats of one vehicle (docs/protocol.md "Heartbeats").

A heartbeat says the sender's epoch, phase, digest and which tables it holds and agrees to,
and - once per ``heartbeat_s`` - how long ago it last heard each roster member (age
buckets), so silence spreads over several hops.  While sharing and not yet planned they go
every ``SHARE_HB_S`` (they are the negative acknowledgements), and an early one
(``hbsoon``) follows a change of state after a jitter.  Heartbeats are spaced at least
``HB_DUTY`` airtimes apart so a big swarm's heartbeats cannot take all of the modem's time,
or under TDMA with ``strategy.share_pace = "slot"`` one per own slot (shoal.vehicle.pace).
It owns :class:`Membership` and the timers ``hb`` and ``hbsoon``.
"""

from __future__ import annotations

from collections.abc import Callable

from shoal.scenario import Scenario

from . import acoustic as ac
from . import pace
from .membership import Membership
from .port import Port
from .radio import CONTROL, DATA, GUARD

HB_SOON = (0.3, 1.2)  # s: jitter of an early heartbeat after a state change
SHARE_HB_S = 3.0  # s: heartbeat period while sharing and not yet planned (they are the NACKs)
HB_DUTY = pace.HB_DUTY  # strategy.share_pace = "duty" (shoal.vehicle.pace)


class Heartbeats:
    """``view() -> (sharing, committed)`` reads the sharing state a heartbeat reports;
    ``on_beat()`` runs after each periodic heartbeat (the lost-member check)."""

    def __init__(self, port: Port, sc: Scenario, view: Callable, on_beat: Callable[[], None],
                 plan_age: Callable[[], float | None] = lambda: None):
        self.p, self.sc, self._plan_age = port, sc, plan_age
        self.members = Membership(port.vid, sc.strategy.lost_after_s)
        self._view, self._on_beat = view, on_beat
        self._last_ages = -1e18  # when a heartbeat last carried the age buckets
        self._last_hb = -1e18  # when a heartbeat was last queued
        self._gap: tuple[int, float] = (-1, 0.0)  # (roster size, least heartbeat spacing)

    def timers(self) -> dict:
        return {"hb": lambda: self._fire("hb"), "hbsoon": lambda: self._fire("hbsoon")}

    def start(self) -> None:
        """Powered on: the first periodic heartbeat after a jitter."""
        self.p.soon("hb", HB_SOON)

    def soon(self) -> None:
        """Something changed: an early heartbeat after a jitter."""
        self.p.soon("hbsoon", HB_SOON)

    def sharing_started(self) -> None:
        """Own table out: heartbeats every SHARE_HB_S until planned, and one soon."""
        p = self.p
        p.timer("hb", min(p.timers.get("hb", 1e18), p.now + SHARE_HB_S))

    def _fire(self, name: str) -> None:
        p = self.p
        gap = self._hb_gap()
        if name == "hbsoon" and p.now < self._last_hb + gap:
            p.timer("hbsoon", self._last_hb + gap)  # too soon for the air: later
            return
        bits = self._age_bits()
        payload = self._heartbeat(bits, self.sc.channel.max_packet_bytes)
        build = None
        if pace.fresh_hb(self.sc, p.txq.mac):
            build = lambda n: self._heartbeat(bits, n)  # noqa: E731
        elif p.txq.pair_max:  # the queued one, unless it must shrink beside a fragment
            build = lambda n: None if n >= len(payload) else self._heartbeat(bits, n)  # noqa: E731
        p.send(payload, pace.hb_prio(p.txq.fill, CONTROL, DATA), "hb", build=build)
        self._last_hb = p.now
        if name == "hb":
            hb = self.sc.strategy.heartbeat_s
            if p.phase == "share":
                hb = min(hb, SHARE_HB_S)
            p.timer("hb", p.now + max(hb, gap) * float(p.rng.uniform(0.9, 1.1)))
            self._on_beat()

    def _hb_gap(self) -> float:
        """Least spacing of two heartbeats: HB_DUTY airtimes of one (roster-sized), as the MAC
        counts airtime (a TDMA vehicle has one slot per frame)."""
        n = len(self.p.roster)
        if self._gap[0] != n:
            size = ac.hb_size(n, ac.best_age_bits(n, self.sc.channel.max_packet_bytes))
            self._gap = (n, pace.hb_gap(self.sc, self.p.txq.mac, self.p.txq.cost(size), GUARD))
        return self._gap[1]

    def _age_bits(self) -> int:
        """The age buckets' width for the next heartbeat: they go once per ``heartbeat_s``
        (the extra heartbeats of the sharing phase are acknowledgements and do without)."""
        p, n = self.p, len(self.p.roster)
        if p.now - self._last_ages >= 0.9 * min(SHARE_HB_S, self.sc.strategy.heartbeat_s):
            self._last_ages = p.now
            return ac.best_age_bits(n, self.sc.channel.max_packet_bytes)
        return 0

    def _heartbeat(self, bits: int, max_len: int) -> bytes | None:
        """A heartbeat of the state now with age buckets of ``bits`` bits, at most
        ``max_len`` bytes with the plan-age byte (left out if it does not fit; coarser
        buckets, down to none, if they do not; None if nothing fits).  Under
        ``strategy.hb_content = "sent"`` the send queue calls this again when the heartbeat
        goes on the air, at most the queued length, or less beside a table fragment
        (:meth:`shoal.vehicle.radio.TxQueue.put`'s ``build``): under TDMA a heartbeat waits
        up to a frame for the own slot, and one built when queued showed tables missing
        that had come meanwhile - stale NACKs that drew needless repairs into the next
        slots (docs/performance.md "#16, third round")."""
        p = self.p
        sh, committed = self._view()
        n = len(p.roster)
        none = (False,) * n
        if ac.hb_size(n, bits) > max_len:
            fit = [b for b in ac.AGE_BITS if b < bits and ac.hb_size(n, b) <= max_len]
            if not fit:
                return None
            bits = fit[-1]
        age = self._plan_age() if committed else None
        if age is not None and ac.hb_size(n, bits) + 1 > max_len:
            age = None  # no room for the plan-age byte: the older layout
        return ac.encode_heartbeat(ac.Heartbeat(
            epoch=p.epoch, phase=p.phase, committed=committed,
            digest=(sh.digest or 0) if sh else 0, nroster=n,
            have=sh.have_bits() if sh else none, agree=sh.agree_bits() if sh else none,
            ages=self.members.ages(p.roster, p.now, bits), age_bits=bits, plan_age=age))
