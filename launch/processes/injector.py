"""The launcher's process faults (kill, restart, pause) during a multi-process run.

The grammar and the timing of faults are in :mod:`shoal.launch.inputs.faults`; the world
applies the channel, camera and compass kinds itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from shoal.launch.inputs.faults import Step, healed_at, process_steps, settle_time

#: (world event kind, its detail's kind) -> the launcher's action
_ACTIONS = {("fault", "kill"): "kill", ("fault", "restart"): "restart",
            ("fault", "pause"): "stop", ("resume", None): "cont"}


@dataclass
class Injector:
    """Applies the process faults of a run (``launch`` is a ``shoal.launch.processes.launch.Launch``).

    ``tick()`` is called from the supervise loop with the latest sim time; the run may end
    only once :meth:`settled` (every step applied and observed, the last fault healed).
    """

    launch: object
    steps: list[Step] = field(default_factory=list)
    applied: list[dict] = field(default_factory=list)
    paused: set[int] = field(default_factory=set)
    restarted_at: dict[int, float] = field(default_factory=dict)
    killed: set[int] = field(default_factory=set)

    def __post_init__(self):
        self.steps = process_steps(self.launch.s)
        self.settle_t = settle_time(self.launch.s)
        self._seen = 0  # world events looked at

    def tick(self, t: float) -> None:
        """Carry out what the world scheduled: it says on ``world/event`` when a vehicle
        is to be killed, restarted, paused or resumed, at the exact step the in-process
        runner does it (docs/sync.md), once that vehicle has handled every step before."""
        events = self.launch.state.events
        while self._seen < len(events):
            ev = events[self._seen]
            self._seen += 1
            action = _ACTIONS.get((ev.kind, ev.detail.get("kind")))
            if action is None or (ev.kind == "fault" and ev.detail.get("source") != "world"):
                continue
            vid = int(ev.detail.get("vehicle", 0))
            step = next((x for x in self.steps if not x.done and x.action == action
                         and x.vehicle == vid), None)
            if step is not None:
                step.done = True
                self._apply(step, float(ev.t))

    def _reporting(self, v: int, state) -> bool:
        """The restarted vehicle's new incarnation is up and has reported."""
        log = state.vehicles.get(v)
        return f"agent/{v}" in state.alive and log is not None and log.latest is not None \
            and log.latest.t >= self.restarted_at[v] and log.fresh

    def _apply(self, step: Step, t: float) -> None:
        sup, name = self.launch.sup, f"agent-{step.vehicle}"
        child = sup.get(name)
        detail = {"kind": step.fault.kind, "vehicle": step.vehicle, "action": step.action,
                  "source": "launcher", "at_s": step.at}
        if step.action == "kill":
            if child is not None and child.poll() is None:
                sup.kill(child, expected="fault kill")
            self.paused.discard(step.vehicle)
            self.killed.add(step.vehicle)
        elif step.action == "restart":
            if child is not None and child.poll() is None:  # a crash-restart of a live one
                sup.kill(child, expected="fault restart", wait=1.0)
            self.paused.discard(step.vehicle)
            new = sup.restart(name)
            self.killed.discard(step.vehicle)
            self.restarted_at[step.vehicle] = t
            detail["pid"] = new.pid
            sup.pids_file(self.launch.out / "pids.json")
        elif step.action == "stop":
            if child is not None and child.poll() is None:
                sup.pause(child)
                self.paused.add(step.vehicle)
                detail["duration_s"] = step.fault.duration_s
        elif step.action == "cont":
            if child is not None and step.vehicle in self.paused:
                sup.resume(child)
            self.paused.discard(step.vehicle)
        rec = {"t": float(t), **detail}
        self.applied.append(rec)
        self.launch.progress.message(f"fault: {step.action} vehicle {step.vehicle} at "
                                     f"t={t:.1f} s")

    def pending(self) -> bool:
        return any(not s.done for s in self.steps)

    def restart_pending(self) -> bool:
        """A restart is still to come (every vehicle dead is then not the end of the run)."""
        return any(not s.done and s.action == "restart" for s in self.steps)

    def settled(self, state) -> bool:
        """Every step done and observed; the sim clock past the last heal."""
        if self.pending() or state.t < self.settle_t:
            return False
        for v in self.killed:  # its liveliness token must be gone
            if f"agent/{v}" in state.alive:
                return False
        return all(self._reporting(v, state) for v in self.restarted_at)

    def heal_time(self) -> float:
        """When the faults healed for the liveness budget (:func:`healed_at`)."""
        return healed_at(self.launch.s, self.launch.state)

    def resume_all(self) -> None:
        """Before shutdown: a stopped process cannot handle SIGTERM."""
        for v in sorted(self.paused):
            child = self.launch.sup.get(f"agent-{v}")
            if child is not None:
                self.launch.sup.resume(child)
        self.paused.clear()
