"""Faults of a run: the ``--fault`` grammar, the scenario's faults and their timing.

Faults come from the scenario's ``[[faults]]`` and from ``shoal run --fault KIND:ARGS@TIME``
(repeatable).  CLI faults are *appended to the scenario* before it is written as
``DIR/scenario.json``, so the resolved scenario reproduces the run and both sources are
handled the same way:

* channel, camera and compass kinds (partition, loss, delay, duplicate, reorder, swizzle,
  blackout, misread, compass-bias) are the world's: it applies them from its own schedule
  at their exact sim time (``World._faults_due``) and says so on ``world/event``;
* process kinds (kill, restart, pause) are the launcher's:
  :class:`shoal.launch.processes.injector.Injector` applies them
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
from dataclasses import dataclass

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
