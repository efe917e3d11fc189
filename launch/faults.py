"""Fault injection for ``shoal run``: the ``--fault`` grammar and the process faults.

Faults come from the scenario's ``[[faults]]`` and from ``shoal run --fault KIND:ARGS@TIME``
(repeatable).  CLI faults are *appended to the scenario* before it is written as
``DIR/scenario.json``, so the resolved scenario reproduces the run and both sources are
handled the same way:

* channel, camera and compass kinds (partition, loss, delay, duplicate, reorder, swizzle,
  blackout, misread, compass-bias) are the world's: it applies them from its own schedule
  at their exact sim time (``World._faults_due``) and says so on ``world/event``;
* process kinds (kill, restart, pause) are the launcher's: :class:`Injector` applies them
  through the supervisor when the world clock (``Clock`` messages) reaches ``at_s`` and
  publishes an ``Event("fault", ...)`` on ``world/event`` (recorded in the MCAP like the
  world's own, with the sim time the launcher observed).

``world-restart`` is refused (exit 2, docs/reliability.md says why).

Grammar (``TIME``, ``DUR`` sim seconds; ``V`` a vehicle id; ``G`` comma-separated ids)::

    kill:V@TIME                 restart:V@TIME            pause:V:DUR@TIME
    partition:G|G[|G...]:DUR@TIME                         partition-oneway:G|G...:DUR@TIME
    loss:P:DUR@TIME   duplicate:P:DUR@TIME   reorder:P:DUR@TIME   (P probability added)
    delay:S:DUR@TIME  (S extra seconds)      swizzle:DUR[:K]@TIME (K vehicles, default N/2)
    blackout:V:DUR@TIME    misread:V:P[:DUR]@TIME    compass-bias:V:DEG@TIME
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import msgspec

from shoal import scenario as sc

PROCESS_KINDS = ("kill", "restart", "pause")
WORLD_KINDS = ("partition", "loss", "delay", "duplicate", "reorder", "swizzle", "blackout",
               "misread", "compass-bias")
#: the argument names of every CLI kind (after KIND:, before @TIME)
GRAMMAR = {
    "kill": ("V",), "restart": ("V",), "pause": ("V", "DUR"),
    "partition": ("GROUPS", "DUR"), "partition-oneway": ("GROUPS", "DUR"),
    "loss": ("P", "DUR"), "duplicate": ("P", "DUR"), "reorder": ("P", "DUR"),
    "delay": ("S", "DUR"), "swizzle": ("DUR", "K?"),
    "blackout": ("V", "DUR"), "misread": ("V", "P", "DUR?"), "compass-bias": ("V", "DEG"),
}
_NUM = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?s?$")


class FaultSpecError(ValueError):
    """A bad ``--fault`` (or an unsupported scenario fault); the message names the problem."""


def _number(text: str, what: str, spec: str) -> float:
    if not _NUM.match(text.strip()):
        raise FaultSpecError(f"--fault {spec!r}: {what} {text!r} is not a number")
    x = float(text.strip().rstrip("s"))
    if not math.isfinite(x):
        raise FaultSpecError(f"--fault {spec!r}: {what} must be finite")
    return x


def _vehicle(text: str, count: int | None, spec: str) -> int:
    if not text.strip().isdigit():
        raise FaultSpecError(f"--fault {spec!r}: vehicle {text!r} is not an id")
    v = int(text)
    if v < 1 or (count is not None and v > count):
        raise FaultSpecError(f"--fault {spec!r}: vehicle {v} is not in 1..{count or 'N'}")
    return v


def _groups(text: str, count: int | None, spec: str) -> list[list[int]]:
    groups = [[_vehicle(v, count, spec) for v in g.split(",") if v.strip()]
              for g in text.split("|")]
    if len(groups) < 2 or any(not g for g in groups):
        raise FaultSpecError(f"--fault {spec!r}: a partition needs two or more non-empty "
                             f"groups like 1,2|3,4")
    flat = [v for g in groups for v in g]
    if len(flat) != len(set(flat)):
        raise FaultSpecError(f"--fault {spec!r}: a vehicle is in two partition groups")
    return groups


def parse(spec: str, count: int | None = None) -> sc.Fault:
    """One ``KIND:ARGS@TIME`` into a :class:`shoal.scenario.Fault`.  Raises FaultSpecError."""
    body, at, when = spec.rpartition("@")
    if not at or not body:
        raise FaultSpecError(f"--fault {spec!r}: expected KIND:ARGS@TIME, e.g. kill:3@60")
    kind, _, rest = body.partition(":")
    kind = kind.strip()
    if kind == "world-restart":
        raise FaultSpecError(f"--fault {spec!r}: world-restart is not supported "
                             "(docs/reliability.md)")
    if kind not in GRAMMAR:
        raise FaultSpecError(f"--fault {spec!r}: unknown kind {kind!r} "
                             f"(one of {', '.join(GRAMMAR)})")
    names = GRAMMAR[kind]
    args = rest.split(":") if rest else []
    need = [n for n in names if not n.endswith("?")]
    if not len(need) <= len(args) <= len(names):
        usage = ":".join(n.rstrip("?") if not n.endswith("?") else f"[{n[:-1]}]" for n in names)
        raise FaultSpecError(f"--fault {spec!r}: {kind} takes {kind}:{usage}@TIME")
    t = _number(when, "time", spec)
    if t < 0:
        raise FaultSpecError(f"--fault {spec!r}: time must be >= 0")
    f: dict = {"at_s": t, "kind": "partition" if kind.startswith("partition") else kind}
    if kind == "partition-oneway":
        f["one_way"] = True
    for name, arg in zip(names, args, strict=False):
        name = name.rstrip("?")
        if name == "V":
            f["vehicle"] = _vehicle(arg, count, spec)
        elif name == "GROUPS":
            f["groups"] = _groups(arg, count, spec)
        elif name == "DUR":
            f["duration_s"] = _number(arg, "duration", spec)
            if f["duration_s"] <= 0:
                raise FaultSpecError(f"--fault {spec!r}: duration must be > 0")
        elif name == "P":
            f["value"] = _number(arg, "probability", spec)
            if not 0.0 <= f["value"] <= 1.0:
                raise FaultSpecError(f"--fault {spec!r}: probability {arg} is not in [0, 1]")
        elif name == "S":
            f["value"] = _number(arg, "delay", spec)
            if f["value"] < 0:
                raise FaultSpecError(f"--fault {spec!r}: delay must be >= 0")
        elif name == "K":
            k = _number(arg, "vehicle count", spec)
            if k != int(k) or k < 1 or (count is not None and k > count):
                raise FaultSpecError(f"--fault {spec!r}: swizzle count {arg} is not in "
                                     f"1..{count or 'N'}")
            f["value"] = k
        elif name == "DEG":
            f["value"] = _number(arg, "bias", spec)
            if abs(f["value"]) > 360:
                raise FaultSpecError(f"--fault {spec!r}: compass bias {arg} is not in "
                                     "[-360, 360] deg")
    try:
        return msgspec.convert(f, sc.Fault)
    except msgspec.ValidationError as e:
        raise FaultSpecError(f"--fault {spec!r}: {e}") from None


def with_cli_faults(s: sc.Scenario, specs: list[str]) -> sc.Scenario:
    """``s`` with the ``--fault`` specs appended to its faults, checked as a whole."""
    new = [parse(x, s.swarm.count) for x in specs]
    out = s
    if new:
        data = sc.to_dict(s)
        data["faults"] = list(data.get("faults") or []) + [msgspec.to_builtins(f) for f in new]
        out = sc.from_dict(data)
    check(out)
    return out


def check(s: sc.Scenario) -> None:
    """Refuse what the launcher cannot do (raises FaultSpecError)."""
    for i, f in enumerate(s.faults):
        if f.kind == "world-restart":
            raise FaultSpecError(f"scenario key 'faults[{i}].kind': world-restart is not "
                                 "supported (docs/reliability.md)")
        if f.kind == "swizzle" and f.value is not None and not 1 <= f.value <= s.swarm.count:
            raise FaultSpecError(f"scenario key 'faults[{i}].value': swizzle clogs 1.."
                                 f"{s.swarm.count} vehicles")


def heal_time(f: sc.Fault) -> float:
    """Sim time after which the fault no longer acts (a kill/restart: when it is applied;
    a fault without a duration lasts to the end, so its effect starts being 'normal')."""
    return f.at_s + (f.duration_s or 0.0)


def settle_time(s: sc.Scenario) -> float:
    """When the last fault has healed (0 without faults; ``shoal.scenario.settle_time``)."""
    return sc.settle_time(s)


def healed_at(s: sc.Scenario, state) -> float:
    """When the faults healed for the liveness budget: the last heal, or a restarted
    vehicle's first report after its restart if later (its new process powers on then).
    From the record alone, so both modes give the same figure (docs/sync.md)."""
    ups = []
    for f in s.faults:
        if f.kind == "restart":
            log = state.vehicles.get(int(f.vehicle))
            first = [t for t, _, _ in (log.timeline if log else ()) if t >= f.at_s]
            ups += first[:1]
    return max([settle_time(s), *ups])


def describe(f: sc.Fault) -> str:
    d = {k: v for k, v in msgspec.to_builtins(f).items() if v not in (None, False)}
    at = d.pop("at_s")
    kind = d.pop("kind")
    return f"t={at:g} s {kind} " + " ".join(f"{k}={v}" for k, v in d.items())


# ------------------------------------------------------------------ process faults
@dataclass
class Step:
    """One signal to send at sim time ``at``: kill, start (restart), stop, cont."""

    at: float
    action: str
    vehicle: int
    fault: sc.Fault
    done: bool = False


def process_steps(s: sc.Scenario) -> list[Step]:
    """The launcher's actions, in time order (a pause is a stop and a cont)."""
    steps = []
    for f in s.faults:
        if f.kind == "kill":
            steps.append(Step(f.at_s, "kill", f.vehicle, f))
        elif f.kind == "restart":
            steps.append(Step(f.at_s, "restart", f.vehicle, f))
        elif f.kind == "pause":
            steps.append(Step(f.at_s, "stop", f.vehicle, f))
            steps.append(Step(f.at_s + f.duration_s, "cont", f.vehicle, f))
    order = {"kill": 0, "cont": 1, "restart": 2, "stop": 3}
    return sorted(steps, key=lambda x: (x.at, order[x.action], x.vehicle))


#: (world event kind, its detail's kind) -> the launcher's action
_ACTIONS = {("fault", "kill"): "kill", ("fault", "restart"): "restart",
            ("fault", "pause"): "stop", ("resume", None): "cont"}


@dataclass
class Injector:
    """Applies the process faults of a run (``launch`` is a ``shoal.launch.run.Launch``).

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


# ------------------------------------------------------------------ in-process fault runs
def run_inproc(s: sc.Scenario, out, run: str | None = None,
               budget_s: float | None = None) -> dict:
    """One fault run in-process (``shoal run --inproc``'s World and Vehicles, virtual
    clock): stepped until the formation is complete *after* every fault settled (or
    ``run.max_sim_s``); returns the summary dict with ``safety`` / ``liveness`` /
    ``accounting`` and ``crash`` (None, or the exception that escaped).  Deterministic:
    the benches' many seeds (bench/faults.py) and the tests of the world's fault kinds."""
    import json
    from pathlib import Path

    from . import safety
    from . import summary as sm
    from .inproc import InprocRun

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run = run or re.sub(r"[^A-Za-z0-9_.-]", "_", f"{s.name}-{s.seed}")
    r = InprocRun(s, run, out)  # records Rx to dead vehicles too, as the bus recorder
    t_complete, crash = None, None
    try:
        while r.world.t < s.run.max_sim_s - 1e-9:
            if r.iterate():  # complete after every fault settled (InprocRun.complete)
                t_complete = r.world.t
                break
    except Exception as e:  # noqa: BLE001 - a crash is the finding
        crash = f"{type(e).__name__}: {e}"
    finally:
        r.close()
    wr = r.world_report()
    summary = sm.assemble(s, r.state, world_report=wr, processes=[], wall_s=r.wall_run,
                          run_wall_s=r.wall_run, converged=t_complete is not None,
                          end_reason="formation complete" if t_complete is not None
                          else ("crash" if crash else "max_sim_s"),
                          run=run, failure=crash, cpu_s=None, recorder=None, mode="inproc")
    summary.update(safety.evaluate(s, out / "run.mcap", wr, t_complete=t_complete,
                                   budget_s=budget_s))
    summary["crash"] = crash
    summary["process_faults"] = r.process_faults
    (out / "world.json").write_text(json.dumps(wr, indent=1, default=sm._default) + "\n")
    sm.write(out / "summary.json", summary)
    return summary
