"""The packets of the acoustic channel as values and columns (world/channel.py's records).

``Delivery`` / ``Fate`` are what callers see; ``_Tx`` is one transmission in a modem queue,
``_Block`` one transmission's packets still in the water, ``Arrivals`` deliveries as numpy
columns (docs/channel.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoal.ids import VehicleId


@dataclass(frozen=True, slots=True)
class Delivery:
    """A packet (or a duplicate copy of one) arriving at ``dst`` at sim time ``t``."""

    pid: int
    src: VehicleId
    dst: VehicleId
    t_sent: float  # the transmission's start on the air
    t: float
    payload: bytes


@dataclass(frozen=True, slots=True)
class Fate:
    """The end of one packet: ``reason`` is None when delivered (``t`` = arrival), else the
    drop reason (``t`` = when it was decided)."""

    pid: int
    src: int
    dst: int
    t: float
    reason: str | None

    @property
    def delivered(self) -> bool:
        return self.reason is None


@dataclass(slots=True)
class _Tx:
    pid: int
    src: VehicleId
    receivers: tuple[VehicleId, ...]
    start: float
    airtime: float
    payload: bytes


@dataclass(slots=True)
class _Block:
    """The packets of one transmission still in the water, sorted by (arrival t, seq):
    ``dup`` marks duplicate copies; ``head`` is the first not yet handed out."""

    pid: int
    src: int
    t_sent: float
    payload: bytes
    t: np.ndarray
    seq: np.ndarray
    dst: np.ndarray
    dup: np.ndarray
    head: int = 0


@dataclass(frozen=True, slots=True)
class Arrivals:
    """Deliveries as columns (:meth:`AcousticChannel.poll_columns`), in arrival order:
    row i is packet (pid[i], dst[i]) from src[i], sent at t_sent[i], arriving at t[i],
    carrying ``payloads[block[i]]``; ``dup[i]`` marks a duplicate copy."""

    pid: np.ndarray
    src: np.ndarray
    dst: np.ndarray
    t_sent: np.ndarray
    t: np.ndarray
    dup: np.ndarray
    block: np.ndarray
    payloads: tuple[bytes, ...]

    def __len__(self) -> int:
        return len(self.t)

    def deliveries(self) -> list[Delivery]:
        pl = self.payloads
        return [Delivery(p, VehicleId(s), VehicleId(d), ts, t, pl[b]) for p, s, d, ts, t, b in
                zip(self.pid.tolist(), self.src.tolist(), self.dst.tolist(),
                    self.t_sent.tolist(), self.t.tolist(), self.block.tolist(), strict=True)]


_EMPTY_I = np.zeros(0, dtype=np.int64)
_EMPTY_F = np.zeros(0, dtype=np.float64)


def _id_or_minus1(v: int) -> int:
    """An id as stored in the fate table (an absurd id from bad input becomes -1)."""
    return int(v) if 0 <= int(v) < 2**62 else -1


def _gather(parts: list[tuple[_Block, int, int]]) -> Arrivals:
    """Rows [lo, hi) of each block, merged into one arrival order (t, then seq)."""
    sl = [(b, slice(lo, hi)) for b, lo, hi in parts]
    t = np.concatenate([b.t[s] for b, s in sl])
    seq = np.concatenate([b.seq[s] for b, s in sl])
    block = np.concatenate([np.full(s.stop - s.start, i, dtype=np.int64)
                            for i, (_, s) in enumerate(sl)])
    order = np.lexsort((seq, t)) if len(parts) > 1 else np.arange(len(t))
    block = block[order]
    pid = np.array([b.pid for b, _ in sl], dtype=np.int64)[block]
    src = np.array([b.src for b, _ in sl], dtype=np.int64)[block]
    t_sent = np.array([b.t_sent for b, _ in sl], dtype=np.float64)[block]
    dst = np.concatenate([b.dst[s] for b, s in sl])[order]
    dup = np.concatenate([b.dup[s] for b, s in sl])[order]
    return Arrivals(pid, src, dst, t_sent, t[order], dup, block,
                    tuple(b.payload for b, _ in sl))


def _positions_of(positions, ids: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) positions of ``ids`` (NaN where unknown) and the mask of the unknown ones:
    in one numpy gather when ``positions`` offers ``take(ids)`` (the world's live view)."""
    take = getattr(positions, "take", None)
    if take is not None:
        return take(ids)
    pos = [positions.get(r) for r in ids]
    absent = np.array([p is None for p in pos], dtype=bool)
    xy = np.array([p if p is not None else (np.nan, np.nan) for p in pos], dtype=float)
    return xy.reshape(len(ids), 2), absent
