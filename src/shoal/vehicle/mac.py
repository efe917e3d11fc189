"""When a vehicle may put its next packet on the water: the MAC (``channel.mac``).

The vehicle's send queue (:class:`shoal.vehicle.radio.TxQueue`) keeps its protocol (order,
priorities, replacement, pacing at the bitrate); a MAC only moves the moment a packet is
released (docs/channel.md, "MAC"):

* ``none``: when the queue says;
* ``aloha``: after a random backoff, uniform in ``[0, ALOHA_SLOTS * N * slot)``, drawn per
  packet from the vehicle's own stream ``stream(seed, "mac", vid)``: N vehicles then offer
  about half a packet per slot, near pure ALOHA's best throughput (1 / 2e at that load);
* ``csma``: at most one packet per ``N`` of its airtimes (its fair share of the medium);
  listening before talking needs the carrier at the modem, so the world's modem does that
  (``world/channel.py``: a due transmission waits while an arrival is already at the
  modem, then a random backoff);
* ``tdma``: vehicle ``k``-th by id sends only inside its slot ``[(m N + k) slot, ... + slot)``
  and only a packet whose airtime plus the longest propagation delay in range ends in it.

``slot`` is ``channel.tdma_slot_s``, or when 0 one maximum-size packet's airtime + ``range_m``
/ ``sound_speed_mps`` + one world step (a timer fires at the first step at or after its
deadline, so a release is at most one step late) + 1 ms.  Pure: sim time comes in, the only
randomness is the generator given.
"""

from __future__ import annotations

import math

import numpy as np

from shoal.ids import vehicle_ids
from shoal.rng import stream
from shoal.scenario import Scenario

#: ALOHA backoff window in slots
ALOHA_SLOTS = 2.0
_EPS = 1e-9


def slot_s(s: Scenario) -> float:
    """The TDMA slot (and the unit of the ALOHA window) of scenario ``s``, seconds."""
    c = s.channel
    if c.tdma_slot_s > 0.0:
        return float(c.tdma_slot_s)
    return 8.0 * c.max_packet_bytes / c.bitrate_bps + c.range_m / c.sound_speed_mps \
        + s.world.dt + 1e-3


class NoMac:
    """Send when the queue says.  ``share``: how many vehicles share the medium (1 when each
    modem has the water to itself, ``channel.collisions = "none"``)."""

    def __init__(self, share: int = 1):
        self.share = int(share)

    def release_at(self, now: float, air: float) -> float:
        return now

    def sent(self, now: float, air: float = 0.0) -> None:
        pass

    def cost(self, air: float) -> float:
        """Medium time one packet of airtime ``air`` costs this vehicle: its airtime times
        the vehicles sharing the medium (its fair share is one N-th of the time)."""
        return air * self.share if self.share != 1 else air


class Aloha(NoMac):
    """A random backoff before every packet."""

    def __init__(self, rng: np.random.Generator, window: float, share: int):
        super().__init__(share)
        self.rng, self.window = rng, float(window)
        self._ready: float | None = None

    def release_at(self, now: float, air: float) -> float:
        if self._ready is None:
            self._ready = now + float(self.rng.uniform(0.0, self.window))
        return max(now, self._ready)

    def sent(self, now: float, air: float = 0.0) -> None:
        self._ready = None

    def cost(self, air: float) -> float:
        return (air + self.window / 2.0) * self.share


class Csma(NoMac):
    """The vehicle's half of CSMA: its fair share of the medium (the modem senses)."""

    def __init__(self, share: int):
        super().__init__(share)
        self._next = -math.inf

    def release_at(self, now: float, air: float) -> float:
        return max(now, self._next)

    def sent(self, now: float, air: float = 0.0) -> None:
        self._next = now + self.share * air


class Tdma(NoMac):
    """Slot ``index`` of ``n`` slots of ``slot`` seconds; a packet must end, heard by the
    farthest vehicle in range (``prop`` s away), inside the slot."""

    def __init__(self, index: int, n: int, slot: float, prop: float):
        super().__init__(n)
        self.index, self.n, self.slot = int(index), int(n), float(slot)
        self.frame = self.n * self.slot
        # a packet longer than slot - prop cannot meet the rule: then it must only fit
        self.prop = float(prop)

    def release_at(self, now: float, air: float) -> float:
        tail = min(self.prop, max(0.0, self.slot - air))
        m = math.floor((now - self.index * self.slot) / self.frame + _EPS)
        for k in (m, m + 1):
            start = k * self.frame + self.index * self.slot
            t = max(now, start)
            if t + air + tail <= start + self.slot + _EPS:
                return t
        return (m + 2) * self.frame + self.index * self.slot

    def cost(self, air: float) -> float:
        return self.frame


def mac_of(c) -> str:
    """``channel.mac`` resolved: "auto" is "tdma" on a shared medium, else "none"."""
    if c.mac != "auto":
        return c.mac
    return "none" if c.collisions == "none" else "tdma"


def make_mac(vid: int, s: Scenario) -> NoMac:
    """The MAC of vehicle ``vid`` under scenario ``s`` (``channel.mac``)."""
    kind = mac_of(s.channel)
    share = s.swarm.count if s.channel.collisions != "none" else 1
    if kind == "aloha":
        return Aloha(stream(s.seed, "mac", vid), ALOHA_SLOTS * share * slot_s(s), share)
    if kind == "csma":
        return Csma(share)
    if kind == "tdma":
        ids = [int(v) for v in vehicle_ids(s.swarm.count)]
        return Tdma(ids.index(int(vid)), len(ids), slot_s(s),
                    s.channel.range_m / s.channel.sound_speed_mps)
    return NoMac(share)
