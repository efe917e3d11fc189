"""The shared acoustic medium: half-duplex modems, collisions at the receiver, carrier sense.

Pure python + numpy (no clock, no IO), used by :class:`shoal.world.channel.AcousticChannel`
when ``channel.collisions`` is not "none" (docs/channel.md, "The shared medium"):

* every transmission that reaches a receiver's position (in range, not cut by a partition,
  both positions known) puts *energy* there over its arrival interval
  ``[t_arrive - airtime, t_arrive)``, whether or not that packet will be decoded (a packet
  dropped as ``loss`` still interferes);
* ``half_duplex``: a modem hears nothing while it transmits: an arrival overlapping one of
  the receiver's own transmissions ``[start, start + airtime)`` is dropped as
  ``half_duplex``;
* ``collisions = "overlap"``: an arrival overlapping any other arrival at the same receiver
  is dropped as ``collision`` (both are, unless one already went as half_duplex);
  ``"capture"``: it survives when its level exceeds the summed power of the overlapping
  arrivals by ``capture_db`` (all modems have the same source level, so only the
  transmission loss matters, :func:`transmission_loss_db`);
* carrier sense (:meth:`Medium.busy_until`): the energy already at a modem at time ``t``
  (arrivals whose interval holds ``t``); what is still travelling towards it is not sensed.

Intervals are half-open and compared with a tolerance of :data:`EPS` seconds, so two
transmissions one airtime apart at equal distance touch but do not overlap.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from shoal.scenario import Channel

#: seconds of overlap ignored (float noise between equal times computed two ways)
EPS = 1e-9
#: carrier frequency used for absorption (kHz): the band of small-AUV modems (the WHOI
#: Micromodem's 25 kHz band; the nanomodem's 24-32 kHz)
CARRIER_KHZ = 25.0
#: spreading exponent: 1.5, "practical spreading" between cylindrical (1) and spherical (2)
SPREADING_K = 1.5


def thorp_db_per_km(f_khz: float) -> float:
    """Thorp's absorption coefficient in dB/km at ``f_khz`` kHz, as given by Stojanovic,
    "On the relationship between capacity and distance in an underwater acoustic
    communication channel", WUWNet 2006, eq. (3)."""
    f2 = f_khz * f_khz
    return 0.11 * f2 / (1 + f2) + 44.0 * f2 / (4100.0 + f2) + 2.75e-4 * f2 + 0.003


_ALPHA = thorp_db_per_km(CARRIER_KHZ)


def transmission_loss_db(d_m: np.ndarray | float) -> np.ndarray:
    """``10 k log10(d) + d/1000 * alpha(f)`` dB (Stojanovic 2006, eq. (1) in dB, d in m,
    referenced to 1 m; distances below 1 m count as 1 m)."""
    d = np.maximum(np.asarray(d_m, dtype=float), 1.0)
    return 10.0 * SPREADING_K * np.log10(d) + d / 1000.0 * _ALPHA


class Medium:
    """Energy in the water per receiver and transmissions per modem (module docstring)."""

    def __init__(self, cfg: Channel, ids: Sequence[int]):
        self.capture = cfg.collisions == "capture"
        self.collide = cfg.collisions != "none"
        self.half_duplex = bool(cfg.half_duplex)
        self.capture_db = float(cfg.capture_db)
        #: how long a record may matter after its end: the longest airtime plus slack
        self._keep = 2.0 * 8.0 * cfg.max_packet_bytes / cfg.bitrate_bps + 1.0
        self._rx: dict[int, list[tuple[float, float, float, int]]] = {int(i): [] for i in ids}
        self._tx: dict[int, list[tuple[float, float]]] = {int(i): [] for i in ids}
        self._pruned = -math.inf

    # ------------------------------------------------------------------ recording
    def transmit(self, src: int, start: float, end: float) -> None:
        """Modem ``src`` is on the air over ``[start, end)``."""
        self._tx[int(src)].append((float(start), float(end)))

    def energy(self, pid: int, dst: np.ndarray, start: np.ndarray, end: np.ndarray,
               dist: np.ndarray) -> None:
        """Transmission ``pid`` arrives at receivers ``dst`` over ``[start, end)``, from
        distances ``dist`` (m)."""
        level = -transmission_loss_db(dist) if self.capture else np.zeros(len(dst))
        rx = self._rx
        for d, s, e, lv in zip(dst.tolist(), start.tolist(), end.tolist(), level.tolist(),
                               strict=True):
            rx[d].append((s, e, lv, pid))

    # ------------------------------------------------------------------ deciding
    def judge(self, pid: int, dst: int, start: float, end: float) -> str | None:
        """The drop reason of the arrival of ``pid`` at ``dst`` over ``[start, end)``
        (``half_duplex`` before ``collision``), or None when it is decoded."""
        if self.half_duplex:
            for s, e in self._tx[dst]:
                if s < end - EPS and e > start + EPS:
                    return "half_duplex"
        if not self.collide:
            return None
        mine, others = 0.0, []
        for s, e, lv, p in self._rx[dst]:
            if p == pid:
                mine = lv
            elif s < end - EPS and e > start + EPS:
                others.append(lv)
        if not others:
            return None
        if not self.capture:
            return "collision"
        noise_db = 10.0 * math.log10(sum(10.0 ** (lv / 10.0) for lv in others))
        return None if mine - noise_db >= self.capture_db else "collision"

    def busy_until(self, vid: int, t: float) -> float | None:
        """Carrier sense at modem ``vid`` at ``t``: the latest end of the arrivals already
        there (``start <= t < end``), or None when the water is quiet."""
        ends = [e for s, e, _, _ in self._rx[int(vid)] if s <= t + EPS and e > t + EPS]
        return max(ends) if ends else None

    def prune(self, now: float) -> None:
        """Forget records that ended long before ``now`` (no arrival still to judge can
        overlap them)."""
        if now - self._pruned < self._keep:
            return
        self._pruned = now
        cut = now - self._keep
        for table in (self._rx, self._tx):
            for k, recs in table.items():
                if recs and recs[0][1] < cut:
                    table[k] = [r for r in recs if r[1] >= cut]
