"""What the launcher knows about a running swarm, built only from bus messages.

:class:`RunState` is fed decoded messages (live from the recorder's subscription, or
replayed from ``run.mcap`` by ``shoal report``) and keeps: the sim clock, ground-truth
tracks, each vehicle's latest :class:`shoal.wire.Status` and its phase timeline, reaction
lag samples and world events.  It decides when the formation is complete:

    every live vehicle's latest Status has phase "arrived" in the same epoch, and the
    vehicles arrived in that epoch are exactly that epoch's members.
"""

from __future__ import annotations

from array import array
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from shoal import formation, keys, wire

ARRIVED = "arrived"
CONSENSUS = "consensus"
#: a vehicle whose plugin failed (shoal.plugins): the run ends with its failure
FAILED = "failed"
#: message types the run state only counts (every Sense and Rx of a run)
_QUIET = frozenset({wire.Sense, wire.Rx, wire.Cmd, wire.Tx})


@dataclass
class VehicleLog:
    """Telemetry of one vehicle: latest status, phase changes ``(t, phase, epoch)``."""

    latest: wire.Status | None = None
    timeline: list[tuple[float, str, int]] = field(default_factory=list)
    arrived_t: dict[int, float] = field(default_factory=dict)  # epoch -> arrival t
    lags: list[float] = field(default_factory=list)
    hampered_ever: bool = False
    #: False from the moment its liveliness token vanished until its next Status: the
    #: latest Status then belongs to a dead incarnation (a restarted process must report
    #: before the formation can count as complete)
    fresh: bool = True


class RunState:
    """Accumulates bus traffic of one run (no IO, no clock: wall times are passed in)."""

    def __init__(self, run: str, count: int, track_dt: float = 0.2):
        self.run = run
        self.count = count
        self.t = 0.0
        self.clock_rtf = 0.0
        self.clock_limit = ""  # what the world says held it back (Clock.limit)
        self.steps = 0
        self.vehicles: dict[int, VehicleLog] = {}
        #: truth track per vehicle, flat ``t, x, y, heading`` doubles, >= track_dt apart
        self.tracks: dict[int, array] = {}
        self.track_dt = track_dt
        self._last_track_t = -1e18
        self.initial: dict[int, tuple[float, float, float]] | None = None
        self.latest_truth: wire.Truth | None = None
        self.events: list[wire.Event] = []
        self.failed: dict[int, str] = {}  # vid -> note of its first "failed" status
        self.by_kind: Counter = Counter()
        self.senders: Counter = Counter()  # vehicle ids seen publishing on their own keys
        self.alive: set[str] = set()       # liveliness tokens currently up (world, agent/<id>)
        self.epoch_start: dict[int, float] = {}
        #: messages refused: "status_spoofed" (a Status whose src is not its key's id)
        self.dropped: Counter = Counter()
        self._parsed: dict[str, tuple | None] = {}
        #: callables ``(key, msg)`` shown every message fed, before it is accounted (the
        #: live view, launch/view/hub.py); they must return at once and never raise
        self.observers: list = []

    # ------------------------------------------------------------------ feeding
    def feed(self, key: str, msg) -> None:
        """Account one decoded wire message received on ``key``."""
        for observe in self.observers:
            observe(key, msg)
        self.by_kind[type(msg).__name__] += 1
        parsed = self._parsed.get(key, False)
        if parsed is False:  # a key is parsed once (a run has a few per vehicle)
            parsed = keys.parse_agent(key)
            if len(self._parsed) < 100_000:
                self._parsed[key] = parsed
        if parsed is not None and parsed[1] in keys.AGENT_KINDS_OUT:
            self.senders[int(parsed[0])] += 1
        if type(msg) in _QUIET:  # the bulk of a big run: counted above, nothing else
            return
        if isinstance(msg, wire.Clock):
            self.t = max(self.t, msg.t)
            self.clock_rtf, self.steps, self.clock_limit = msg.rtf, msg.step, msg.limit
        elif isinstance(msg, wire.Truth):
            self._truth(msg)
        elif isinstance(msg, wire.Status):
            if parsed is not None and int(parsed[0]) != int(msg.src):
                self.dropped["status_spoofed"] += 1  # another vehicle's name: not its word
                return
            self._status(msg)
        elif isinstance(msg, wire.Event):
            self.events.append(msg)

    def _truth(self, msg: wire.Truth) -> None:
        self.t = max(self.t, msg.t)
        self.latest_truth = msg
        if self.initial is None:
            self.initial = {p.id: (p.x, p.y, p.heading_deg) for p in msg.poses}
        if msg.t - self._last_track_t < self.track_dt:
            return
        self._last_track_t = msg.t
        for p in msg.poses:
            self.tracks.setdefault(int(p.id), array("d")).extend((msg.t, p.x, p.y, p.heading_deg))

    def _status(self, msg: wire.Status) -> None:
        log = self.vehicles.setdefault(int(msg.src), VehicleLog())
        prev = log.latest
        if prev is None or (prev.phase, prev.epoch) != (msg.phase, msg.epoch):
            log.timeline.append((msg.t, msg.phase, msg.epoch))
        if msg.phase == ARRIVED and (msg.epoch not in log.arrived_t or (
                prev is not None and prev.phase == CONSENSUS and prev.epoch == msg.epoch)):
            # a consensus vehicle that loops again after its stop (strategy.consensus_stop
            # "formation") arrives anew: t_cvg is its last arrival
            log.arrived_t[msg.epoch] = msg.t
        self.epoch_start.setdefault(msg.epoch, msg.t)
        if msg.lag_ms > 0:
            log.lags.append(msg.lag_ms)
        log.hampered_ever |= msg.hampered
        if msg.phase == FAILED and int(msg.src) not in self.failed:
            self.failed[int(msg.src)] = msg.note
        log.latest = msg
        log.fresh = True

    def liveliness(self, key: str, put: bool) -> None:
        """A liveliness token ``shoal/<run>/alive/<who>`` appeared (put) or vanished."""
        base = keys.alive(self.run, "")
        if not str(key).startswith(base):
            return
        who = str(key)[len(base):]
        (self.alive.add if put else self.alive.discard)(who)
        if not put and who.startswith("agent/") and who[6:].isdigit() \
                and int(who[6:]) in self.vehicles:
            self.vehicles[int(who[6:])].fresh = False

    # ------------------------------------------------------------------ queries
    def live_agents(self) -> set[int]:
        return {int(w.split("/")[1]) for w in self.alive if w.startswith("agent/")}

    def phase_counts(self) -> Counter:
        return Counter(v.latest.phase for v in self.vehicles.values() if v.latest is not None)

    def final_epoch(self) -> int | None:
        """The highest epoch any live vehicle reports (all vehicles if none is live)."""
        live = self.live_agents() or set(self.vehicles)
        epochs = [self.vehicles[v].latest.epoch for v in live
                  if v in self.vehicles and self.vehicles[v].latest is not None]
        return max(epochs) if epochs else None

    def plugin_failure(self) -> str | None:
        """The run's failure when a vehicle reported phase "failed" (a plugin broke its
        contract, :mod:`shoal.plugins`): the lowest such vehicle id and its note."""
        if not self.failed:
            return None
        vid = min(self.failed)
        return f"vehicle {vid}: {self.failed[vid] or 'failed'}"

    def complete(self) -> bool:
        """The formation is complete (see the module docstring; ``shoal.formation``)."""
        live = self.live_agents()
        return formation.complete(
            {v: (log.latest if log.fresh else None) for v, log in self.vehicles.items()}, live)

    def t_cvg(self) -> float | None:
        """Sim time at which the last member of the final epoch reported arrival."""
        e = self.final_epoch()
        if e is None:
            return None
        times = [v.arrived_t.get(e) for v in self.vehicles.values()
                 if v.latest is not None and v.latest.epoch == e]
        return max(times) if times and None not in times else None

    def plan_of_epoch(self, epoch: int) -> dict[int, wire.Status]:
        """The latest status of every vehicle that reports ``epoch`` with a slot."""
        return {vid: v.latest for vid, v in sorted(self.vehicles.items())
                if v.latest is not None and v.latest.epoch == epoch and v.latest.ord is not None
                and v.latest.slot is not None}

    def position_at(self, vid: int, t: float) -> tuple[float, float] | None:
        """Ground-truth position of ``vid`` at the last truth sample not after ``t``."""
        tr = self.track_array(vid)
        if not len(tr):
            return None
        i = max(0, int(np.searchsorted(tr[:, 0], t, side="right")) - 1)
        return float(tr[i, 1]), float(tr[i, 2])

    def track_array(self, vid: int) -> np.ndarray:
        """(T, 4) array of ``t, x, y, heading_deg`` for one vehicle."""
        return np.frombuffer(self.tracks.get(vid, array("d")), float).reshape(-1, 4).copy()

    def lags(self) -> np.ndarray:
        return np.asarray([x for v in self.vehicles.values() for x in v.lags], float)

    def phase_durations(self, t_end: float) -> dict[int, dict[str, float]]:
        """Sim seconds each vehicle spent in each phase, up to ``t_end``."""
        out: dict[int, dict[str, float]] = {}
        for vid, v in sorted(self.vehicles.items()):  # in id order: the same sums in any
            # order of arrival (multi-process runs learn of the vehicles in wall order)
            acc: Counter = Counter()
            for (t0, phase, _), nxt in zip(v.timeline, v.timeline[1:] + [(t_end, "", 0)],
                                           strict=True):
                acc[phase] += max(0.0, min(nxt[0], t_end) - t0)
            out[vid] = dict(acc)
        return out
