"""``shoal run SCENARIO --inproc``: the same World and Vehicle code in ONE process.

No Zenoh, no real time, no threads: a virtual clock and a fixed event order, so the same
scenario and seed give the same ``summary.json`` bit for bit (apart from the wall-clock
keys listed in :data:`shoal.launch.analysis.summary.WALL_CLOCK_KEYS`).  The world
(:class:`shoal.world.sim.World`, its channel model included) and the vehicles
(:class:`shoal.vehicle.machine.Vehicle`) are exactly the objects the world and agent
processes drive; only the adapters differ (docs/scaling.md):

One iteration, at world state ``k`` (sim time ``t_k``), the model of docs/sync.md that the
world process and its vehicle processes follow too:

1. the vehicles' outputs that take effect now - published while handling step
   ``k - r`` (``r`` = ``vehicle.reaction_s`` in steps) - go to the world in (vehicle id,
   order) order: ``Cmd`` / ``Tx`` bytes to ``World.handle`` (the bus's decode path), a
   ``Status`` to the completion check;
2. the run ends here if the formation is complete by those Statuses (and every fault has
   healed), or at ``run.max_sim_s``;
3. ``World.step()`` -> step ``k + 1``'s messages, in the world's deterministic order; each
   is recorded and fed to the run state, and each vehicle's Senses and Rx of the step form
   its batch, handed to its :class:`shoal.vehicle.host.Host` (also when only a timer of
   it is due); what the host publishes is recorded at once and waits for its step;
4. process faults (``kill``, ``restart``, ``pause``) due by ``t_{k+1}`` are applied.

Every message is encoded and decoded strictly, as on the bus: one that does not decode is
recorded as ``raw`` and a vehicle drops it and counts it (``adapter_drop_<kind>_<reason>``
in its Status counters), exactly as the agent process does.  ``Status.lag_ms`` is 0 (the
wall time each delivery took is reported under ``reaction_lag_ms``, a wall-clock key).
"""

from __future__ import annotations

import heapq
import time
from pathlib import Path

import msgspec
import numpy as np

from shoal import formation, keys, wire
from shoal import scenario as sc
from shoal.rng import stream
from shoal.vehicle.host import Host, step_of

#: process faults this runner applies itself (the world applies the channel/camera kinds)
PROCESS_FAULTS = ("kill", "restart", "pause")
#: at most this many handle-time samples are kept for the reaction-lag percentiles
LAG_SAMPLES = 200_000


class Adapter:
    """One vehicle's in-process adapter: its Host and what the runner keeps around it."""

    __slots__ = ("vid", "host", "alive", "paused_until", "held", "cmd_key", "tx_key",
                 "status_key")

    def __init__(self, vid: int, scenario: sc.Scenario, run: str):
        self.vid = vid
        self.host = Host(vid, scenario, stream(scenario.seed, "vehicle", vid))
        self.alive = True
        self.paused_until = -1.0
        self.held: tuple[list, list] = ([], [])
        self.cmd_key = keys.agent(run, vid, "cmd")
        self.tx_key = keys.agent(run, vid, "tx")
        self.status_key = keys.agent(run, vid, "status")

    @property
    def vehicle(self):
        return self.host.vehicle


class InprocRun:
    """World + N vehicles + run state (+ recorder), stepped by :meth:`run`."""

    _keys = {"cmd": lambda a: a.cmd_key, "tx": lambda a: a.tx_key,
             "status": lambda a: a.status_key}

    def __init__(self, s: sc.Scenario, run: str, out: Path | None = None,
                 record: bool = True, clock=time.perf_counter):
        from shoal.launch.analysis.state import RunState
        from shoal.world.sim import World

        self.s, self.run_name, self.out, self.clock = s, run, out, clock
        self.world = World(s, run)
        self.state = RunState(run, s.swarm.count)
        self.adapters = {int(v): Adapter(int(v), s, run) for v in self.world.ids}
        self.r = sc.reaction_steps(s)
        #: (timer step, vid): when a vehicle must be handed a step even without messages
        self.timers: list[tuple[int, int]] = []
        #: state k -> [(vid, message)] published by the vehicles, taking effect at k
        self.due: dict[int, list] = {}
        #: each vehicle's latest Status that took effect (None: none since it (re)started)
        self.effective: dict[int, wire.Status | None] = dict.fromkeys(self.adapters)
        self.settle_t = sc.settle_time(s)
        self.recorder = None
        if record and out is not None:
            from shoal.launch.analysis.recorder import Recorder

            self.recorder = Recorder(out / "run.mcap", {"run": run, "scenario": s.name,
                                                        "seed": s.seed, "mode": "inproc"})
        self._faults = sorted((f for f in s.faults if f.kind in PROCESS_FAULTS),
                              key=lambda f: f.at_s)
        self.process_faults: list[dict] = []
        self.lags = np.zeros(LAG_SAMPLES)
        self.n_lags = 0
        self.lag_max = 0.0
        self.handled = 0
        self.end_reason = ""
        self.stop_reason = "signal"  # the world process's word for why the clock stopped
        self.failure: str | None = None
        self.wall_run = 0.0
        self.interrupted: str | None = None
        self._paused: set[int] = set()
        #: world / vehicle messages that did not decode, by reason (recorded as raw)
        self.invalid: dict[str, int] = {}
        for who in ["world", *(f"agent/{v}" for v in self.adapters)]:
            self.state.liveliness(keys.alive(run, who), True)

    # ------------------------------------------------------------------ bus stand-in
    def _bus(self, key: str, msg) -> tuple[bytes, object | None, str]:
        """A message crossing the bus: encoded, decoded strictly as every receiver does,
        counted by the run state and recorded.  Returns (bytes, decoded message, "") or
        (bytes, None, reason) when it does not decode: then it is recorded as ``raw``, as
        the recorder does, and a vehicle drops it, as the agent does."""
        data = wire.encode(msg)
        rec = self.recorder
        try:
            got = wire.decode(data)
        except wire.WireError as e:
            self.invalid[e.reason] = self.invalid.get(e.reason, 0) + 1
            if rec is not None:
                rec.write_raw(key, data, e.reason, self._ns())
            return data, None, e.reason
        self.state.feed(key, got)
        if rec is not None:
            rec.write(key, got, self._ns())
        return data, got, ""

    def _ns(self) -> int:
        """Publish time of a message = the sim time, in ns (deterministic)."""
        return int(round(self.world.t * 1e9))

    # ------------------------------------------------------------------ vehicles
    def _deliver(self, a: Adapter, step: int, senses: list, rxs: list) -> None:
        """World step ``step``'s batch to a live vehicle (held while it is paused)."""
        if a.paused_until > self.world.t:
            a.held[0].extend(senses)
            a.held[1].extend(rxs)
            return
        t0 = self.clock()
        out = a.host.deliver(step, step * self.s.world.dt, senses, rxs)
        self._lag(self.clock() - t0)
        self._published(a, out, step)

    def _published(self, a: Adapter, msgs: list, step: int) -> None:
        """What a vehicle published handling ``step``: on the bus now, in effect at
        ``step + r``."""
        if msgs:
            due = self.due.setdefault(step + self.r, [])
            for m in msgs:
                kind = "cmd" if type(m) is wire.Cmd else ("tx" if type(m) is wire.Tx
                                                          else "status")
                data, got, _ = self._bus(self._keys[kind](a), m)
                due.append((a.vid, kind, got if kind == "status" else data))
        nxt = a.host.next_timer()
        if nxt is not None:
            heapq.heappush(self.timers, (step_of(nxt, self.s.world.dt), a.vid))

    def _lag(self, dt: float) -> None:
        self.handled += 1
        if self.n_lags < LAG_SAMPLES:
            self.lags[self.n_lags] = dt
            self.n_lags += 1
        if dt > self.lag_max:
            self.lag_max = dt

    def _apply_due(self) -> None:
        """Step 1 of the iteration: the outputs that take effect at this state."""
        items = self.due.pop(self.world.steps, None)
        if not items:
            return
        items.sort(key=lambda x: x[0])  # stable: each vehicle's own order is kept
        w = self.world
        for vid, kind, m in items:
            if kind == "status":
                if m is not None:
                    self.effective[vid] = m
            else:
                w.handle(vid, kind, m)

    def complete(self) -> bool:
        """The formation is complete by the Statuses in effect, after every fault."""
        if self.world.t + 1e-9 < self.settle_t or self._faults or self._paused:
            return False
        live = {v for v, a in self.adapters.items() if a.alive}
        return formation.complete(self.effective, live)

    def _due_timers(self, step: int) -> set[int]:
        """Vehicles with a timer due at ``step`` (stale heap entries skipped)."""
        out = set()
        dt = self.s.world.dt
        while self.timers and self.timers[0][0] <= step:
            _, vid = heapq.heappop(self.timers)
            nxt = self.adapters[vid].host.next_timer()
            if nxt is not None and step_of(nxt, dt) <= step:
                out.add(vid)
        return out

    # ------------------------------------------------------------------ process faults
    def _process_faults(self) -> None:
        t, step = self.world.t, self.world.steps
        for vid in sorted(self._paused):  # SIGCONT: what it was sent meanwhile, as one step
            a = self.adapters[vid]
            if a.paused_until <= t + 1e-9:
                self._paused.discard(vid)
                a.paused_until = -1.0
                (senses, rxs), a.held = a.held, ([], [])
                if a.alive:
                    self._deliver(a, step, senses, rxs)
                    self._bus(keys.world(self.run_name, "event"),
                              wire.Event(t=t, kind="resume", detail={"vehicle": vid}))
        while self._faults and self._faults[0].at_s <= t + 1e-9:
            f = self._faults.pop(0)
            a = self.adapters.get(int(f.vehicle))
            if a is None or not a.alive and f.kind != "restart":
                continue  # (as the world process: a dead vehicle can only be restarted)
            if f.kind in ("kill", "restart"):
                if a.alive:
                    self._kill(a)
                if f.kind == "restart":  # a new process: a fresh Vehicle, powered on anew
                    self.adapters[a.vid] = Adapter(a.vid, self.s, self.run_name)
                    self.state.liveliness(keys.alive(self.run_name, f"agent/{a.vid}"), True)
            elif f.kind == "pause":  # SIGSTOP: its steps wait, its timers wait
                a.paused_until = t + float(f.duration_s or 0.0)
                self._paused.add(a.vid)
            rec = {"t": t, "kind": f.kind, "vehicle": int(f.vehicle)}
            self.process_faults.append(rec)
            self._bus(keys.world(self.run_name, "event"), wire.Event(
                t=t, kind="fault", detail={"kind": f.kind, "vehicle": int(f.vehicle),
                                           "source": "world"}))

    def _kill(self, a: Adapter) -> None:
        """Its process is gone: what it published that has not taken effect is lost."""
        a.alive = False
        self.effective[a.vid] = None
        for items in self.due.values():
            items[:] = [x for x in items if x[0] != a.vid]
        self.state.liveliness(keys.alive(self.run_name, f"agent/{a.vid}"), False)
        self.world.link_lost(a.vid)  # as the world process does when the token goes

    # ------------------------------------------------------------------ the loop
    def step(self) -> None:
        """Steps 3-4 of the iteration (see the module docstring)."""
        batches: dict[int, tuple[list, list]] = {}  # each vehicle's Senses and Rx
        for key, msg in self.world.step():
            _, got, reason = self._bus(key, msg)
            dst = getattr(msg, "dst", None)
            if dst is None:
                continue
            a = self.adapters[int(dst)]
            if not a.alive:  # recorded above (the world publishes it), nobody reads it
                continue
            if got is None:
                a.host.drop(f"{'sense' if isinstance(msg, wire.Sense) else 'rx'}_{reason}")
                continue
            b = batches.get(a.vid)
            if b is None:
                b = batches[a.vid] = ([], [])
            b[type(got) is wire.Rx].append(got)
        step = self.world.steps
        for vid in self._due_timers(step):
            batches.setdefault(vid, ([], []))
        for vid in sorted(batches):
            a = self.adapters[vid]
            if a.alive:
                self._deliver(a, step, *batches[vid])
        if self._faults or self._paused:
            self._process_faults()

    def iterate(self) -> bool:
        """One iteration (module docstring); True when the run ends here, complete."""
        self._apply_due()
        if self.complete():
            return True
        self.step()
        return False

    def run(self, progress=None, should_stop=lambda: None) -> bool:
        """Step until the formation is complete, ``max_sim_s``, or ``should_stop()`` says why.

        Returns True when the formation was complete.
        """
        max_t = self.s.run.max_sim_s
        wall0 = self.clock()
        self.begin()
        try:
            while True:
                if self.iterate():
                    self.end_reason, self.stop_reason = "formation complete", "complete"
                    return True
                if self.world.t >= max_t - 1e-9:
                    self.end_reason = f"max_sim_s ({max_t:g} s) reached"
                    self.stop_reason = "max_sim_s"
                    return False
                failed = self.state.plugin_failure()
                if failed:
                    self.failure, self.end_reason = failed, "failure"
                    return False
                why = should_stop()
                if why:
                    self.interrupted = why
                    self.end_reason = f"interrupted ({why})"
                    return False
                if progress is not None and self.world.steps % 20 == 0:
                    progress(self)
        finally:
            self.wall_run = self.clock() - wall0
            self.end()
            # the last sim time seen is the world's own (truth comes only every 1/truth_hz)
            self.state.t = max(self.state.t, self.world.t)

    def begin(self) -> None:
        """What a run with processes records before the first step: the launcher's
        ``Ctl(start)``, the world's ``start`` event."""
        self._bus(keys.ctl(self.run_name), wire.Ctl(cmd="start"))
        self._bus(keys.world(self.run_name, "event"), wire.Event(t=0.0, kind="start"))

    def end(self) -> None:
        """... and after the last: the world's ``stop`` event, the launcher's
        ``Ctl(stop)``, every live vehicle's last Status (its process stopping)."""
        t = self.world.t
        self._bus(keys.world(self.run_name, "event"),
                  wire.Event(t=t, kind="stop", detail={"reason": self.stop_reason}))
        self._bus(keys.ctl(self.run_name), wire.Ctl(cmd="stop"))
        for a in self.adapters.values():
            if a.alive and a.host.started:
                st = a.host.status(a.host.vehicle.status(), note="agent stopping")
                self._bus(a.status_key, msgspec.structs.replace(st, t=a.host.now))

    # ------------------------------------------------------------------ the record
    def world_report(self) -> dict:
        """``World.report()`` plus the fields the world process adds to world.json."""
        rep = dict(self.world.report())
        rep.update({"run": self.run_name, "sim_s": float(self.world.t),
                    "wall_s": self.wall_run, "rtf_target": self.s.run.rtf,
                    "rtf_achieved": self.world.t / self.wall_run if self.wall_run > 0 else 0.0,
                    "stop_reason": self.stop_reason, "mode": "inproc", "bus_invalid": dict(self.invalid),
                    "process_faults": self.process_faults})
        return rep

    def lag_stats(self) -> dict:
        x = self.lags[: self.n_lags] * 1000.0
        if not x.size:
            return {"p50": None, "p95": None, "max": None, "n": 0}
        return {"p50": float(np.percentile(x, 50)), "p95": float(np.percentile(x, 95)),
                "max": float(self.lag_max * 1000.0), "n": int(self.handled)}

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
