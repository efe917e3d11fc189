"""What every protocol of a vehicle shares: the clock it was given, where it is in the swarm,
and the ways out (a command, a packet, a timer, a status).

:class:`shoal.vehicle.machine.Vehicle` owns one :class:`Port` and hands it to each protocol
(:mod:`.tables`, :mod:`.heartbeats`, :mod:`.coordination`, :mod:`.navigation`); a protocol
keeps its own state and timers and reads or writes only the port's fields listed here —
never another protocol's attributes.  Pure: ``now`` is the sim time the adapter gave, the
only randomness is ``rng``.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from shoal import wire

from . import acoustic as ac
from .events import SendCmd, SetTimer
from .radio import TxQueue


class Port:
    """The shared context of one vehicle's protocols (see the module docstring).

    ``phase``, ``epoch`` and ``roster`` are written by the vehicle only (its epoch
    changes and phase transitions); the protocols read them.
    """

    def __init__(self, vid: int, rng: np.random.Generator, txq: TxQueue, on_phase):
        self.vid = int(vid)
        self.rng = rng
        self.txq = txq
        self.now = 0.0
        self.phase = "scan"
        self.epoch: ac.Epoch = (0, 0)
        self.roster: tuple[int, ...] = ()
        self.counters: Counter[str] = Counter()
        self.timers: dict[str, float] = {}
        self.out: list = []
        self._on_phase = on_phase
        self._seq = 0
        self._rs_key: tuple[int, ...] | None = None
        self._rs: frozenset[int] = frozenset()

    def cmd(self, action) -> int:
        """Send an autopilot/camera command; its sequence number."""
        self._seq += 1
        self.out.append(SendCmd(wire.Cmd(src=self.vid, seq=self._seq, t=self.now,
                                         action=action)))
        return self._seq

    def timer(self, name: str, at: float) -> None:
        """(Re)arm timer ``name`` for sim time ``at``."""
        self.timers[name] = float(at)
        self.out.append(SetTimer(name, float(at)))

    def soon(self, name: str, lo_hi: tuple[float, float]) -> None:
        """Arm ``name`` after a uniform jitter, unless it is armed already."""
        if name not in self.timers:
            self.timer(name, self.now + float(self.rng.uniform(*lo_hi)))

    def send(self, payload: bytes, prio: int, key: object = None, cancel=None,
             build=None) -> None:
        """Queue an acoustic packet (sent when the queue and the MAC allow; ``build``:
        :meth:`shoal.vehicle.radio.TxQueue.put`)."""
        self.txq.put(payload, prio, key, self.phase, cancel, build)

    def set_phase(self, phase: str) -> None:
        if phase != self.phase:
            self.phase = phase
            self._on_phase()

    def in_roster(self, v: int) -> bool:
        """``v in self.roster`` in O(1) (a set rebuilt when the roster tuple changes)."""
        if self._rs_key is not self.roster:
            self._rs_key, self._rs = self.roster, frozenset(self.roster)
        return v in self._rs
