"""``shoal run SCENARIO --inproc``: the same World and Vehicle code in ONE process.

No Zenoh, no real time, no threads: a virtual clock and a fixed event order, so the same
scenario and seed give the same ``summary.json`` bit for bit (apart from the wall-clock
keys listed in :data:`shoal.launch.summary.WALL_CLOCK_KEYS`).  The world
(:class:`shoal.world.sim.World`, its channel model included) and the vehicles
(:class:`shoal.vehicle.machine.Vehicle`) are exactly the objects the world and agent
processes drive; only the adapters differ (docs/scaling.md):

One iteration (sim time t -> t + dt):

1. ``World.step()`` -> the step's outbound messages, in the world's deterministic order
   (events, clock + truth, every Sense in id order, Rx in arrival order);
2. each message in that order: world messages go to the run state (and ``run.mcap``); a
   Sense goes to its vehicle, ``Vehicle.handle(event, t)``; then each vehicle's Rx of the
   step, in arrival order, as one ``RxBatch`` (each reception handled at its own ``Rx.t``;
   the vehicles in the order of their first Rx; a single Rx, or a vehicle paused or not
   yet on, gets ``RxEvent`` s).  A vehicle's actions are applied at once and in order — ``SendCmd`` and ``Transmit`` become the
   bytes of a ``Cmd`` / ``Tx`` handed to ``World.handle`` (the same decode path as the bus),
   ``Publish`` a Status for the run state, ``SetTimer`` an entry in a timer heap.  Every
   message is encoded and decoded strictly, as on the bus: one that does not decode is
   recorded as ``raw`` and a vehicle drops it and counts it (``adapter_drop_<kind>_<reason>``
   in its Status counters), exactly as the agent process does;
3. timers due by t fire in ``(deadline, vehicle id, name)`` order (a timer set while firing
   and already due fires in the same round);
4. scheduled process faults (``kill``, ``restart``, ``pause``) due by t are applied.

Differences from the multi-process adapter (agents/process.py), on purpose: a vehicle's
commands reach the world before the next step (a perfectly fast agent: zero reaction lag in
sim time); timers fire at step resolution (dt) with ``now`` = the world's t instead of at
the next Sense; ``Status.lag_ms`` is 0 (the wall time each handle call took is measured
separately and reported under ``reaction_lag_ms``, a wall-clock key).
"""

from __future__ import annotations

import heapq
import json
import os
import sys
import time
from pathlib import Path

import msgspec
import numpy as np

from shoal import keys, wire
from shoal import scenario as sc
from shoal.rng import stream
from shoal.vehicle.events import (
    Publish,
    RxBatch,
    RxEvent,
    SendCmd,
    SenseEvent,
    SetTimer,
    Start,
    TimerEvent,
    Transmit,
)
from shoal.vehicle.machine import Vehicle

from .signals import Interrupt

EXIT_OK, EXIT_FAIL, EXIT_INPUT, EXIT_NOT_CONVERGED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: process faults this runner applies itself (the world applies the channel/camera kinds)
PROCESS_FAULTS = ("kill", "restart", "pause")
MAX_TIMER_ROUNDS = 100
#: at most this many handle-time samples are kept for the reaction-lag percentiles
LAG_SAMPLES = 200_000


class Adapter:
    """One vehicle's in-process adapter: the Vehicle, its timers, its outbound numbering."""

    __slots__ = ("vid", "vehicle", "timers", "started", "tx_seq", "received", "alive",
                 "paused_until", "held", "cmd_key", "tx_key", "status_key", "drops")

    def __init__(self, vid: int, scenario: sc.Scenario, run: str):
        self.vid = vid
        self.vehicle = Vehicle(vid, scenario, stream(scenario.seed, "vehicle", vid))
        self.timers: dict[str, float] = {}
        self.started = False
        self.tx_seq = 0
        self.received = 0
        self.alive = True
        self.paused_until = -1.0
        self.held: list = []
        self.drops: dict[str, int] = {}
        self.cmd_key = keys.agent(run, vid, "cmd")
        self.tx_key = keys.agent(run, vid, "tx")
        self.status_key = keys.agent(run, vid, "status")


class InprocRun:
    """World + N vehicles + run state (+ recorder), stepped by :meth:`run`."""

    def __init__(self, s: sc.Scenario, run: str, out: Path | None = None,
                 record: bool = True, clock=time.perf_counter):
        from shoal.world.sim import World

        from .state import RunState

        self.s, self.run_name, self.out, self.clock = s, run, out, clock
        self.world = World(s, run)
        self.state = RunState(run, s.swarm.count)
        self.adapters = {int(v): Adapter(int(v), s, run) for v in self.world.ids}
        self.timers: list[tuple[float, int, str]] = []
        self.recorder = None
        if record and out is not None:
            from .recorder import Recorder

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
        self.failure: str | None = None
        self.wall_run = 0.0
        self.interrupted: str | None = None
        self._status_seen = False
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
    def _record(self, key: str, msg) -> None:
        """Record ``msg`` on ``key`` without feeding the run state (for subclasses)."""
        if self.recorder is not None:
            self.recorder.write(key, msg, self._ns())

    def _undecodable(self, a: Adapter, kind: str, reason: str) -> None:
        """A Sense / Rx for ``a`` that did not decode: dropped and counted, as the agent does."""
        a.received += 1
        a.drops[f"{kind}_{reason}"] = a.drops.get(f"{kind}_{reason}", 0) + 1

    def _deliver(self, a: Adapter, msg) -> None:
        """A decoded Sense / Rx to a live vehicle (held while it is paused)."""
        if not a.alive:
            return
        if a.paused_until > self.world.t:
            a.held.append(msg)
            return
        a.received += 1
        now = float(msg.t)
        event = SenseEvent(msg) if isinstance(msg, wire.Sense) else RxEvent(msg)
        t0 = self.clock()
        if not a.started:
            a.started = True
            if isinstance(msg, wire.Sense):  # the compass first, then power on (as the agent)
                self._execute(a, a.vehicle.handle(event, now), now)
                event = None
            self._execute(a, a.vehicle.handle(Start(), now), now)
        if event is not None:
            self._execute(a, a.vehicle.handle(event, now), now)
        self._lag(self.clock() - t0)

    def _deliver_rx(self, a: Adapter, rxs: list[wire.Rx]) -> None:
        """A vehicle's receptions of one step, as one :class:`RxBatch` (one by one if it
        is paused or not yet powered on: the first message powers it on)."""
        if not a.alive:
            return
        if len(rxs) == 1 or not a.started or a.paused_until > self.world.t:
            for rx in rxs:
                self._deliver(a, rx)
            return
        a.received += len(rxs)
        now = float(rxs[-1].t)
        t0 = self.clock()
        self._execute(a, a.vehicle.handle(RxBatch(tuple(rxs)), now), now)
        self._lag(self.clock() - t0)

    def _lag(self, dt: float) -> None:
        self.handled += 1
        if self.n_lags < LAG_SAMPLES:
            self.lags[self.n_lags] = dt
            self.n_lags += 1
        if dt > self.lag_max:
            self.lag_max = dt

    def _execute(self, a: Adapter, actions, now: float) -> None:
        w = self.world
        for act in actions:
            if isinstance(act, SendCmd):
                w.handle(a.vid, "cmd", self._bus(a.cmd_key, act.cmd)[0])
            elif isinstance(act, Transmit):
                a.tx_seq += 1
                tx = wire.Tx(src=a.vid, dst=act.dst, seq=a.tx_seq, t=now, payload=act.payload)
                w.handle(a.vid, "tx", self._bus(a.tx_key, tx)[0])
            elif isinstance(act, Publish):
                counters = dict(act.status.counters)
                counters.update({f"adapter_drop_{k}"[:64]: v for k, v in a.drops.items()})
                counters["adapter_received"] = a.received
                st = msgspec.structs.replace(act.status, lag_ms=0.0, counters=counters)
                self._bus(a.status_key, st)
                self._status_seen = True
            elif isinstance(act, SetTimer):
                a.timers[act.name] = act.at
                heapq.heappush(self.timers, (act.at, a.vid, act.name))

    def _fire_timers(self) -> None:
        now = self.world.t
        for _ in range(MAX_TIMER_ROUNDS):
            if not self.timers or self.timers[0][0] > now:
                return
            while self.timers and self.timers[0][0] <= now:
                at, vid, name = heapq.heappop(self.timers)
                a = self.adapters[vid]
                if a.timers.get(name) != at or not a.alive or not a.started:
                    continue  # replaced, or the vehicle is gone
                if a.paused_until > now:
                    heapq.heappush(self.timers, (a.paused_until, vid, name))
                    a.timers[name] = a.paused_until
                    continue
                del a.timers[name]
                t0 = self.clock()
                self._execute(a, a.vehicle.handle(TimerEvent(name), now), now)
                self._lag(self.clock() - t0)

    # ------------------------------------------------------------------ process faults
    def _process_faults(self) -> None:
        t = self.world.t
        while self._faults and self._faults[0].at_s <= t + 1e-9:
            f = self._faults.pop(0)
            a = self.adapters.get(int(f.vehicle))
            if a is None:
                continue
            if f.kind in ("kill", "restart"):
                a.alive = False
                a.timers.clear()
                self.state.liveliness(keys.alive(self.run_name, f"agent/{a.vid}"), False)
                self.world.link_lost(a.vid)  # as the world process does when the token goes
                if f.kind == "restart":  # a new process: a fresh Vehicle, powered on anew
                    fresh = Adapter(a.vid, self.s, self.run_name)
                    self.adapters[a.vid] = fresh
                    self.state.liveliness(keys.alive(self.run_name, f"agent/{a.vid}"), True)
            elif f.kind == "pause":  # SIGSTOP: inbound messages wait, timers wait
                a.paused_until = t + float(f.duration_s or 0.0)
                self._paused.add(a.vid)
            self.process_faults.append({"t": t, "kind": f.kind, "vehicle": int(f.vehicle)})
        for vid in sorted(self._paused):
            a = self.adapters[vid]
            if a.paused_until <= t:  # SIGCONT: the queued messages, in order
                self._paused.discard(vid)
                held, a.held = a.held, []
                for msg in held:
                    self._deliver(a, msg)

    # ------------------------------------------------------------------ the loop
    def step(self) -> None:
        batches: dict[int, list[wire.Rx]] = {}  # each vehicle's Rx of this step, in order
        for key, msg in self.world.step():
            _, got, reason = self._bus(key, msg)
            dst = getattr(msg, "dst", None)
            if dst is None:
                continue
            a = self.adapters[int(dst)]
            if not a.alive:  # recorded above (the world publishes it), nobody reads it
                continue
            if got is None:
                self._undecodable(a, "sense" if isinstance(msg, wire.Sense) else "rx", reason)
            elif type(got) is wire.Rx:
                b = batches.get(a.vid)
                if b is None:
                    batches[a.vid] = [got]
                else:
                    b.append(got)
            else:
                self._deliver(a, got)
        for vid, rxs in batches.items():  # the world sends every Sense of a step first
            self._deliver_rx(self.adapters[vid], rxs)
        self._fire_timers()
        if self._faults or self._paused:
            self._process_faults()

    def run(self, progress=None, should_stop=lambda: None) -> bool:
        """Step until the formation is complete, ``max_sim_s``, or ``should_stop()`` says why.

        Returns True when the formation was complete.
        """
        max_t = self.s.run.max_sim_s
        wall0 = self.clock()
        try:
            while True:
                self.step()
                if self._status_seen:
                    self._status_seen = False
                    if self.state.complete():
                        self.end_reason = "formation complete"
                        return True
                if self.world.t >= max_t - 1e-9:
                    self.end_reason = f"max_sim_s ({max_t:g} s) reached"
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
            # the last sim time seen is the world's own (truth comes only every 1/truth_hz)
            self.state.t = max(self.state.t, self.world.t)

    # ------------------------------------------------------------------ the record
    def world_report(self) -> dict:
        """``World.report()`` plus the fields the world process adds to world.json."""
        rep = dict(self.world.report())
        rep.update({"run": self.run_name, "sim_s": float(self.world.t),
                    "wall_s": self.wall_run, "rtf_target": self.s.run.rtf,
                    "rtf_achieved": self.world.t / self.wall_run if self.wall_run > 0 else 0.0,
                    "stop_reason": "inproc", "mode": "inproc", "bus_invalid": dict(self.invalid),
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


# ---------------------------------------------------------------------- the command
def execute(args, s: sc.Scenario, out: Path, run: str, on_run=None) -> int:
    """``shoal run --inproc``: run, write the outputs, print the table; the exit code
    (``on_run(r)`` is called with the :class:`InprocRun` before it starts: the view)."""
    from . import report, scenarios
    from . import summary as sm
    from .progress import Progress, format_line

    wall0 = time.monotonic()
    cpu0 = time.process_time()
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("world.json", "summary.json", "pids.json", "replay.mp4", "run.mcap"):
        (out / stale).unlink(missing_ok=True)
    scenarios.write_resolved(out, s)
    tty = {"auto": None, "always": True, "never": False}[getattr(args, "progress", "auto")]
    bar = Progress(sys.stdout, tty)
    r = InprocRun(s, run, out, record=not getattr(args, "no_record", False))
    if on_run is not None:
        on_run(r)

    def progress(rr: InprocRun) -> None:
        wall = time.monotonic()
        if bar.due(wall):
            try:
                err = sm.live_errors(s, rr.state)
            except Exception:  # a half-formed plan mid-run must never stop the run
                err = None
            bar.draw(wall, format_line(rr.world.t, bar.rtf(wall, rr.world.t),
                                       dict(rr.state.phase_counts()), err, s.swarm.count))

    converged = False
    with Interrupt() as sig:
        try:
            converged = r.run(progress if bar.enabled else None, sig)
        except Exception as e:  # a bug must still leave a summary saying what happened
            r.failure = f"{type(e).__name__}: {e}"
            r.end_reason = "failure"
        finally:
            bar.close()
            r.close()
    code = EXIT_OK
    from .recorder import tail as record_tail

    try:
        world_report = r.world_report()
        (out / "world.json").write_text(json.dumps(world_report, indent=1, default=sm._default)
                                        + "\n")
        summary = sm.assemble(
            s, r.state, world_report=world_report,
            processes=[{"name": "inproc", "pid": os.getpid(), "exit_code": 0}],
            wall_s=time.monotonic() - wall0, run_wall_s=r.wall_run, converged=converged,
            end_reason=r.end_reason, run=run, failure=r.failure,
            cpu_s={"launcher": time.process_time() - cpu0, "children": 0.0},
            recorder={"messages": r.recorder.count, "raw": r.recorder.raw_count,
                      "tail": record_tail(world_report, r.state.by_kind["Rx"])}
            if r.recorder else None,
            reaction_lag_ms=r.lag_stats(), mode="inproc")
        from . import safety  # the same checks of the recording as a multi-process run

        summary.update(safety.evaluate(s, out / "run.mcap", world_report,
                                       t_complete=r.world.t if converged else None,
                                       budget_s=getattr(args, "liveness_budget", None)))
        sm.write(out / "summary.json", summary)
        report.render_trajectories(summary, r.state, out / "trajectories.png")
        if getattr(args, "video", False):  # as a multi-process run does (run.finish)
            from . import video

            try:
                video.write(out / "replay.mp4", summary, r.state)
            except ValueError as e:
                print(f"warning: no video: {e}", file=sys.stderr)
        print(report.table(summary))
    except Exception as e:
        print(f"error: could not write the run's outputs: {type(e).__name__}: {e}",
              file=sys.stderr)
        return EXIT_FAIL
    if r.interrupted:
        print(f"interrupted ({r.interrupted})", file=sys.stderr)
        return EXIT_INTERRUPTED
    if r.failure:
        print(f"error: {r.failure}", file=sys.stderr)
        code = EXIT_FAIL
    elif not converged:
        print(f"formation not complete: {r.end_reason}", file=sys.stderr)
        code = EXIT_NOT_CONVERGED
    print(f"outputs in {out}: summary.json, "
          + ("run.mcap, " if r.recorder else "") + "trajectories.png"
          + (", replay.mp4" if (out / "replay.mp4").exists() else "") + " (in-process run)")
    return code
