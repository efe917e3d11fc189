"""The acoustic medium: every vehicle-to-vehicle packet passes through here.

Pure python + numpy: no zenoh, no pymunk, no clock.  Time (``now``) and vehicle positions
are passed in by the world loop; randomness comes from the generator given at construction
(the world passes ``shoal.rng.stream(seed, "channel")``).  Semantics (docs/channel.md,
docs/architecture.md "Traffic accounting"):

* A *transmission* is one Tx accepted by a sender's modem: one airtime, its bytes counted
  once.  It addresses one *packet* per receiver (every other vehicle for a broadcast,
  ``dst`` 0; one for a unicast).  ``pid`` numbers transmissions, so a packet is (pid, dst).
* Each sender's modem sends its queue one transmission after another: transmission k starts
  when k-1's airtime (``8 * len(payload) / bitrate``) is over, so a sender's throughput never
  exceeds the bitrate.  At most ``queue_limit`` transmissions may wait behind the one on the
  air; more are dropped as ``queue_full``.
* A transmission's fate per receiver is decided when it starts, from the positions given at
  the first ``submit``/``poll`` call at or after its start time (at most one world step
  late): beyond ``range_m`` -> ``range``; link cut by a partition -> ``partition``; else lost
  with probability ``loss + loss_per_100m * d / 100 (+ loss burst)`` -> ``loss``; else it
  arrives at ``t_start + airtime + d / sound_speed (+ delay burst)`` plus, with probability
  ``reorder_p``, a uniform extra delay up to ``reorder_delay_s``.  With probability
  ``duplicate_p`` an extra copy arrives up to ``reorder_delay_s`` later (counted in
  ``duplicates``, never in ``packets_delivered``).
* Every packet ends delivered or dropped with a reason, so at any time
  ``packets_sent == packets_delivered + sum(packets_dropped) + in_flight`` exactly; after
  :meth:`AcousticChannel.finish` ``in_flight`` is 0 (what was still in the water is dropped
  as ``in_flight``).
* The shared medium (``channel.collisions`` not "none", :mod:`shoal.world.medium`): a
  packet due for delivery is dropped as ``half_duplex`` when its receiver was transmitting
  during its arrival, or as ``collision`` when another arrival overlapped it there;
  ``channel.mac = "csma"``: a modem whose transmission is due while it senses a carrier
  waits for the end of that arrival plus a random backoff (:data:`CSMA_BACKOFF` of one
  maximum airtime, drawn from ``stream(seed, "csma", vehicle)``), its queue behind it.
  With ``collisions = "none"`` none of this exists: the channel is the one before the medium.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from shoal.ids import BROADCAST, VehicleId
from shoal.rng import stream
from shoal.scenario import Channel

from .fates import DELIVERED, FateTable
from .impairments import BURST_KINDS, Impairments
from .medium import Medium
from .packets import (
    _EMPTY_F,
    _EMPTY_I,
    Arrivals,
    Delivery,
    Fate,
    _Block,
    _gather,
    _id_or_minus1,
    _positions_of,
    _Tx,
)

__all__ = ["AcousticChannel", "Arrivals", "Delivery", "Fate", "BURST_KINDS", "REASONS"]

#: reasons the channel itself produces (``reject`` may add others, e.g. "malformed")
REASONS = ("range", "partition", "loss", "queue_full", "oversize", "invalid", "absent",
           "in_flight", "half_duplex", "collision")
#: CSMA backoff window after a sensed carrier, as a fraction of one maximum-size airtime
CSMA_BACKOFF = 0.25

class AcousticChannel:
    """The shared acoustic medium of one run (see the module docstring for the model)."""

    def __init__(self, cfg: Channel, rng: np.random.Generator, ids: Sequence[VehicleId],
                 seed: int = 0):
        self.cfg = cfg
        self.rng = rng
        self.ids: tuple[VehicleId, ...] = tuple(sorted(VehicleId(int(i)) for i in ids))
        if len(set(self.ids)) != len(self.ids) or any(i <= 0 for i in self.ids):
            raise ValueError(f"vehicle ids must be distinct and >= 1: {list(ids)}")
        self._idset = frozenset(self.ids)
        self._others: dict[VehicleId, tuple[VehicleId, ...]] = {}  # broadcast receivers
        self._pids = itertools.count()
        self._seq = 0  # tie-breaker for heaps (deterministic FIFO order): the next number
        self._now = 0.0
        self._modem_free = {i: 0.0 for i in self.ids}  # end of the last scheduled airtime
        self._waiting = {i: 0 for i in self.ids}  # transmissions queued, not yet started
        self._starts: list[tuple[float, int, _Tx]] = []  # heap of pending transmissions
        #: packets in the water, one block per transmission (:class:`_Block`), as a heap of
        #: (next arrival t, its seq, block number, block)
        self._arrivals: list[tuple[float, int, int, _Block]] = []
        self._nblocks = 0
        #: partitions and bursts (the world's channel faults)
        self.impair = Impairments(self._idset)
        self.packets_sent = 0
        self.packets_delivered = 0
        self.dropped: dict[str, int] = {}
        self.transmissions = 0
        self.bytes_sent = 0
        self.duplicates = 0
        self._in_flight = 0
        #: per-packet fates, columnar (a long run has millions of packets)
        self.fate_table = FateTable()
        #: the shared medium (None: every modem has the water to itself)
        self.medium = Medium(cfg, self.ids) if cfg.collisions != "none" else None
        self._polled = 0.0  # the last poll's time (what the medium may forget)
        self._csma = ({i: stream(seed, "csma", i) for i in self.ids}
                      if self.medium is not None and cfg.mac == "csma" else None)
        self.deferrals = 0

    # ------------------------------------------------------------------ public API
    def airtime(self, nbytes: int) -> float:
        """Seconds on the air for a payload of ``nbytes`` bytes."""
        return 8.0 * nbytes / self.cfg.bitrate_bps

    def submit(self, now: float, src: VehicleId, dst: VehicleId, payload: bytes,
               positions: Mapping[VehicleId, tuple[float, float]]) -> int:
        """Hand a Tx of vehicle ``src`` to its modem (``dst`` 0 = broadcast); return its pid.

        Bad addressing (unknown ``src`` or ``dst``, ``dst == src``) is one packet dropped as
        ``invalid``; a payload over ``max_packet_bytes`` drops every addressed packet as
        ``oversize``; a full modem queue drops them as ``queue_full``.  Never raises on input.
        """
        self._advance(now, positions)
        pid = next(self._pids)
        src, dst = VehicleId(int(src)), VehicleId(int(dst))
        if src not in self._idset or (dst != BROADCAST and (dst not in self._idset or dst == src)):
            self._drop_now(pid, src, (dst,), now, "invalid")
            return pid
        receivers = self._broadcast_receivers(src) if dst == BROADCAST else (dst,)
        self.packets_sent += len(receivers)
        if len(payload) > self.cfg.max_packet_bytes:
            self._record(pid, src, receivers, now, "oversize")
        elif self._waiting[src] >= self.cfg.queue_limit:
            self._record(pid, src, receivers, now, "queue_full")
        else:
            self._schedule(now, pid, src, receivers, bytes(payload))
            self._advance(now, positions)
        return pid

    def reject(self, now: float, src: VehicleId, reason: str) -> None:
        """A Tx from ``src`` that did not decode: one packet dropped with ``reason``."""
        pid = next(self._pids)
        self._drop_now(pid, VehicleId(int(src)), (BROADCAST,), now, str(reason))

    def poll(self, now: float, positions: Mapping[VehicleId, tuple[float, float]]
             ) -> list[Delivery]:
        """Every delivery (and duplicate copy) due by ``now``, in arrival order."""
        return self.poll_columns(now, positions).deliveries()

    def poll_columns(self, now: float, positions: Mapping[VehicleId, tuple[float, float]]
                     ) -> Arrivals:
        """:meth:`poll` as columns (no object per packet): what the world loop uses."""
        self._advance(now, positions)
        taken: list[tuple[_Block, int, int]] = []
        arrivals = self._arrivals
        while arrivals and arrivals[0][0] <= now:
            _, _, _, b = heapq.heappop(arrivals)
            end = int(np.searchsorted(b.t, now, side="right"))
            taken.append((b, b.head, end))
            b.head = end
            if end < len(b.t):
                self._push(b)
        if not taken:
            return Arrivals(_EMPTY_I, _EMPTY_I, _EMPTY_I, _EMPTY_F, _EMPTY_F,
                            np.zeros(0, dtype=bool), _EMPTY_I, ())
        cols = _gather(taken)
        if self.medium is not None:
            cols = self._judge(cols)
            self.medium.prune(self._polled)
        self._polled = now
        n_dup = int(cols.dup.sum())
        self.duplicates += n_dup
        first = ~cols.dup
        n_first = len(cols) - n_dup
        if n_first:
            self.packets_delivered += n_first
            self._in_flight -= n_first
            self.fate_table.append(cols.pid[first], cols.src[first], cols.dst[first],
                                   cols.t[first], 0)
        return cols

    def set_partition(self, groups: Iterable[Iterable[int]], one_way: bool, until: float) -> None:
        """Cut links between groups until ``until`` (:meth:`Impairments.set_partition`)."""
        self.impair.set_partition(groups, one_way, until)

    def clear_partition(self) -> None:
        self.impair.clear_partition()

    def set_burst(self, kind: str, value: float, until: float) -> None:
        """A loss / delay / duplicate / reorder burst until ``until`` (:class:`Impairments`)."""
        self.impair.set_burst(kind, value, until)

    def queued(self, src: VehicleId) -> int:
        """Transmissions of ``src`` waiting behind the one on the air."""
        return self._waiting.get(VehicleId(int(src)), 0)

    def finish(self, now: float) -> None:
        """End of run: every packet still queued or in the water is dropped as ``in_flight``."""
        self._now = max(self._now, float(now))
        while self._starts:
            _, _, tx = heapq.heappop(self._starts)
            self._waiting[tx.src] -= 1
            self._in_flight -= len(tx.receivers)
            self._record(tx.pid, tx.src, tx.receivers, self._now, "in_flight")
        if self._arrivals:
            left = [(b, b.head, len(b.t)) for _, _, _, b in self._arrivals]
            cols = _gather(left)
            first = ~cols.dup
            n = int(first.sum())
            if n:
                self._in_flight -= n
                self.dropped["in_flight"] = self.dropped.get("in_flight", 0) + n
                self.fate_table.append(cols.pid[first], cols.src[first], cols.dst[first],
                                       np.full(n, self._now), self.fate_table.code("in_flight"))
        self._arrivals.clear()

    def accounting(self) -> dict:
        """Traffic counters (JSON-able).  sent == delivered + sum(dropped) + in_flight."""
        return {
            "packets_sent": self.packets_sent,
            "packets_delivered": self.packets_delivered,
            "packets_dropped": dict(sorted(self.dropped.items())),
            "in_flight": self._in_flight,
            "transmissions": self.transmissions,
            "bytes_sent": self.bytes_sent,
            "duplicates": self.duplicates,
            **({"csma_deferrals": self.deferrals} if self._csma is not None else {}),
        }

    @property
    def fates(self) -> list[Fate]:
        """Every decided packet, in the order decided (built on demand: use
        :meth:`fate_arrays` for large runs)."""
        return self.fate_table.fates()

    def fate_arrays(self) -> dict[str, np.ndarray]:
        """Fates as numpy columns: pid, src, dst, t, code; ``reasons[code]`` names a code
        (0 = delivered)."""
        return self.fate_table.arrays()

    # ------------------------------------------------------------------ internals
    def _broadcast_receivers(self, src: VehicleId) -> tuple[VehicleId, ...]:
        rx = self._others.get(src)
        if rx is None:
            rx = self._others[src] = tuple(j for j in self.ids if j != src)
        return rx

    def _schedule(self, now: float, pid: int, src: VehicleId, receivers, payload: bytes):
        start = max(now, self._modem_free[src])
        air = self.airtime(len(payload))
        self._modem_free[src] = start + air
        self._waiting[src] += 1
        self._in_flight += len(receivers)
        self.transmissions += 1
        self.bytes_sent += len(payload)
        tx = _Tx(pid, src, receivers, start, air, payload)
        heapq.heappush(self._starts, (start, self._seq, tx))
        self._seq += 1

    def _advance(self, now: float, positions) -> None:
        now = float(now)
        if now < self._now:
            raise ValueError(f"channel time went backwards: {now} < {self._now}")
        self._now = now
        while self._starts and self._starts[0][0] <= now:
            _, _, tx = heapq.heappop(self._starts)
            if self._csma is not None and self._defer(tx):
                continue
            self._waiting[tx.src] -= 1
            self._start(tx, positions)

    def _defer(self, tx: _Tx) -> bool:
        """CSMA: if modem ``tx.src`` senses a carrier at ``tx.start``, move ``tx`` and the
        transmissions queued behind it to the carrier's end plus a random backoff."""
        busy = self.medium.busy_until(tx.src, tx.start)
        if busy is None:
            return False
        window = CSMA_BACKOFF * self.airtime(self.cfg.max_packet_bytes)
        delta = busy + float(self._csma[tx.src].uniform(0.0, window)) - tx.start
        self.deferrals += 1
        tx.start += delta
        self._modem_free[tx.src] += delta
        moved = [(start + delta, seq, t) for start, seq, t in self._starts if t.src == tx.src]
        for _, _, t in moved:
            t.start += delta
        self._starts = [e for e in self._starts if e[2].src != tx.src] + moved
        self._starts.append((tx.start, self._seq, tx))
        self._seq += 1
        heapq.heapify(self._starts)
        return True

    def _start(self, tx: _Tx, positions) -> None:
        """Decide the fate of every packet of ``tx`` as it goes on the air (vectorised)."""
        cfg, t0 = self.cfg, tx.start
        rx = np.array(tx.receivers, dtype=np.int64)
        n = len(rx)
        if n == 0:
            return
        p0 = positions.get(tx.src)
        xy, absent = _positions_of(positions, tx.receivers)
        if p0 is None:
            absent[:] = True
        d = np.hypot(*(xy - (np.asarray(p0, dtype=float) if p0 is not None else np.nan)).T)
        u = self.rng.random((5, n))  # loss, duplicate, reorder?, reorder delay, dup delay
        p_loss = np.clip(cfg.loss + cfg.loss_per_100m * d / 100.0 + self.impair.active("loss", t0),
                         0.0, 1.0)
        reason = np.full(n, DELIVERED, dtype=object)
        reason[u[0] < p_loss] = "loss"
        reason[self.impair.cut(int(tx.src), rx, t0)] = "partition"
        reason[d > cfg.range_m] = "range"
        reason[absent] = "absent"
        ok = reason == DELIVERED
        for why in ("range", "partition", "loss", "absent"):
            sel = reason == why
            if sel.any():
                self._in_flight -= int(sel.sum())
                self._record(tx.pid, tx.src, tuple(rx[sel]), t0, why)
        reorder_p = min(1.0, cfg.reorder_p + self.impair.active("reorder", t0))
        dup_p = min(1.0, cfg.duplicate_p + self.impair.active("duplicate", t0))
        arrive = (t0 + tx.airtime + d / cfg.sound_speed_mps + self.impair.active("delay", t0)
                  + np.where(u[2] < reorder_p, u[3] * cfg.reorder_delay_s, 0.0))
        if self.medium is not None:
            self.medium.transmit(tx.src, t0, t0 + tx.airtime)
            heard = ok | (reason == "loss")  # lost packets are still sound in the water
            self.medium.energy(int(tx.pid), rx[heard], arrive[heard] - tx.airtime,
                               arrive[heard], d[heard])
            if len(tx.receivers) == 1 and p0 is not None:
                self._overheard(tx, positions, p0)
        if not ok.any():
            return
        dup = u[1] < dup_p
        ks = np.flatnonzero(ok)
        # numbering as if each packet, then its copy, took the next heap number in turn
        cnt = 1 + dup[ks]
        seq0 = self._seq + np.cumsum(cnt) - cnt
        self._seq += int(cnt.sum())
        kd = ks[dup[ks]]
        t_first = arrive[ks]
        t_copy = arrive[kd] + u[4, kd] * cfg.reorder_delay_s
        t = np.concatenate([t_first, t_copy])
        seq = np.concatenate([seq0, seq0[dup[ks]] + 1])
        dst = np.concatenate([rx[ks], rx[kd]])
        isdup = np.concatenate([np.zeros(len(ks), dtype=bool), np.ones(len(kd), dtype=bool)])
        order = np.lexsort((seq, t))
        self._push(_Block(int(tx.pid), int(tx.src), t0, tx.payload, t[order], seq[order],
                          dst[order], isdup[order]))

    def _overheard(self, tx: _Tx, positions, p0) -> None:
        """A unicast's sound at the other modems in range (not cut, positions known)."""
        others = tuple(j for j in self._broadcast_receivers(tx.src) if j != tx.receivers[0])
        if not others:
            return
        xy, absent = _positions_of(positions, others)
        d = np.hypot(*(xy - np.asarray(p0, dtype=float)).T)
        rx = np.array(others, dtype=np.int64)
        on = ~absent & (d <= self.cfg.range_m) & ~self.impair.cut(int(tx.src), rx, tx.start)
        t = tx.start + d[on] / self.cfg.sound_speed_mps + self.impair.active("delay", tx.start)
        self.medium.energy(int(tx.pid), rx[on], t, t + tx.airtime, d[on])

    def _judge(self, cols: Arrivals) -> Arrivals:
        """The medium's verdict on each first copy due: drop the half-duplex and collided
        ones (recorded at their arrival time), keep the rest (duplicate copies pass)."""
        medium, pl = self.medium, cols.payloads
        keep = np.ones(len(cols), dtype=bool)
        for k in np.flatnonzero(~cols.dup).tolist():
            t = float(cols.t[k])
            air = self.airtime(len(pl[int(cols.block[k])]))
            why = medium.judge(int(cols.pid[k]), int(cols.dst[k]), t - air, t)
            if why is not None:
                keep[k] = False
                self._in_flight -= 1
                self._record(int(cols.pid[k]), int(cols.src[k]), (int(cols.dst[k]),), t, why)
        if keep.all():
            return cols
        return Arrivals(cols.pid[keep], cols.src[keep], cols.dst[keep], cols.t_sent[keep],
                        cols.t[keep], cols.dup[keep], cols.block[keep], pl)

    def _push(self, b: _Block) -> None:
        h = b.head
        heapq.heappush(self._arrivals, (float(b.t[h]), int(b.seq[h]), self._nblocks, b))
        self._nblocks += 1

    def _drop_now(self, pid: int, src: int, dsts, t: float, reason: str) -> None:
        self.packets_sent += len(dsts)
        self._record(pid, _id_or_minus1(src), [_id_or_minus1(d) for d in dsts], t, reason)

    def _record(self, pid: int, src: int, dsts, t: float, reason: str) -> None:
        self.dropped[reason] = self.dropped.get(reason, 0) + len(dsts)
        n = len(dsts)
        self.fate_table.append([pid] * n, [int(src)] * n, [int(d) for d in dsts], [t] * n,
                               self.fate_table.code(reason))
