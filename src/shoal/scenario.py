"""Scenario schema (docs/design.md "Scenario files"): strict, validated, with defaults.

A scenario is TOML text turned into immutable structs.  Unknown keys, wrong types and
impossible values raise :class:`ScenarioError` whose message names the key, e.g.
``scenario key 'pattern.d_e': Expected `float` > 0.0``.  ``--set section.key=value``
overrides are applied to the raw table before validation, so they are checked the same
way.  Reading files is the caller's job (``shoal.launch.inputs.scenarios``); this module is pure.
"""

import math
import re
import tomllib
from typing import Annotated, Any, Literal

import msgspec

from . import plugins
from .schema import (  # noqa: F401  (re-exported: the schema's names are the scenario's)
    _S,
    ASSIGNMENTS,
    COLLISIONS,
    CONTROLLERS,
    FAULT_KINDS,
    MACS,
    PRESETS,
    XY,
    Angle,
    Camera,
    Channel,
    Circle,
    Coord,
    Fault,
    Noise,
    NonNeg,
    Obstacle,
    Pattern,
    PluginName,
    Pos,
    Prob,
    Run,
    Spawn,
    Strategy,
    Swarm,
    Vehicle,
    World,
)


class ScenarioError(ValueError):
    """A bad scenario; ``key`` is the dotted key at fault (may be empty for the root)."""

    def __init__(self, key: str, problem: str):
        self.key, self.problem = key, problem
        super().__init__(f"scenario key '{key}': {problem}" if key else f"scenario: {problem}")


class Scenario(_S):
    name: Annotated[str, msgspec.Meta(min_length=1, max_length=128)]
    swarm: Swarm
    seed: Annotated[int, msgspec.Meta(ge=0, le=2**63 - 1)] = 0
    description: str = ""
    pattern: Pattern = Pattern()
    strategy: Strategy = Strategy()
    run: Run = Run()
    world: World = World()
    vehicle: Vehicle = Vehicle()
    camera: Camera = Camera()
    channel: Channel = Channel()
    noise: Noise = Noise()
    obstacles: tuple[Obstacle, ...] = ()
    faults: tuple[Fault, ...] = ()

    def __post_init__(self):
        for f in self.faults:
            for vid in ([f.vehicle] if f.vehicle is not None else []) + \
                    [v for g in (f.groups or ()) for v in g]:
                if vid > self.swarm.count:
                    raise ValueError(f"fault '{f.kind}' names vehicle {vid} of {self.swarm.count}")


# ------------------------------------------------------------------------ loading
_PATH = re.compile(r"\$((?:\.[A-Za-z_][\w-]*|\[\d+\])*)")


def _key_of(err: msgspec.ValidationError) -> tuple[str, str]:
    text = str(err)
    problem, _, where = text.rpartition(" - at `")
    if not problem:
        problem, where = text, ""
    key = ""
    m = _PATH.match(where.rstrip("`")) if where else None
    if m:
        key = m.group(1).lstrip(".")
    unknown = re.match(r"Object contains unknown field `([^`]+)`", problem)
    if unknown:
        key = f"{key}.{unknown.group(1)}" if key else unknown.group(1)
        problem = "unknown key"
    missing = re.match(r"Object missing required field `([^`]+)`", problem)
    if missing:
        key = f"{key}.{missing.group(1)}" if key else missing.group(1)
        problem = "required key is missing"
    return key, problem


#: The named profiles (``strategy.profile``): the value of every switch a scenario leaves
#: out, per section.  "shoal" is the schema's defaults (so leaving the profile out changes
#: nothing); "paper" is the paper's reading of each (docs/parameters.md "Profiles").
PROFILES: dict[str, dict[str, dict[str, str]]] = {
    "shoal": {
        "strategy": {"beta": "cosine", "hampered": "detour", "loop_scan": "sector",
                     "step": "estimate", "stop_rule": "mean", "settle": "adwcc",
                     "outliers": "reject", "scan_motion": "sweep", "rocks": "share",
                     "consensus_stop": "formation", "share_pace": "slot",
                     "commit": "agreed", "settle_wait": "own", "early_abandon": "return",
                     "hb_content": "sent", "hb_tab": "apart",
                     "transit": "dead-reckoned", "crossing": "priority", "blocked_slot": "stay",
                     "routes": "replan", "unreachable": "stop"},
        "noise": {"move": "relative"},
    },
    "paper": {
        "strategy": {"beta": "paper", "hampered": "adwcc", "loop_scan": "full",
                     "step": "adwcc", "stop_rule": "paper", "settle": "none",
                     "outliers": "keep", "scan_motion": "stop", "rocks": "none",
                     "consensus_stop": "formation", "share_pace": "duty",
                     "commit": "agreed", "settle_wait": "own", "early_abandon": "stay",
                     "hb_content": "queued", "hb_tab": "apart",
                     "transit": "dead-reckoned", "crossing": "give_way", "blocked_slot": "stay",
                     "routes": "once", "unreachable": "loop"},
        "noise": {"move": "paper"},
    },
}
DEFAULT_PROFILE = "shoal"


def resolve_profile(data: dict[str, Any]) -> dict[str, Any]:
    """A copy of the raw table with every switch it leaves out set from its
    ``strategy.profile`` (:data:`PROFILES`); the profile itself is written in, so the
    result (``scenario.json``) reads the same with no profile step.  Pure; idempotent.
    Raises :class:`ScenarioError` on an unknown profile, listing the profiles."""
    strategy = data.get("strategy", {})
    if not isinstance(strategy, dict):
        return data  # the schema names the bad section
    name = strategy.get("profile", DEFAULT_PROFILE)
    if not isinstance(name, str) or name not in PROFILES:
        raise ScenarioError("strategy.profile", f"unknown profile {name!r}; profiles: "
                            + ", ".join(sorted(PROFILES)))
    out = dict(data)
    for section, switches in PROFILES[name].items():
        given = out.get(section, {})
        if not isinstance(given, dict):
            continue
        out[section] = {**switches, **given}
    out["strategy"] = {**out["strategy"], "profile": name}
    return out


def _choices(key: str, problem: str) -> str:
    """An enum key's problem with its choices listed (the Literal of that field)."""
    if not problem.startswith("Invalid enum value"):
        return problem
    tp: Any = Scenario
    for part in key.split("."):
        fields = {f.name: f.type for f in msgspec.structs.fields(tp)} \
            if isinstance(tp, type) and issubclass(tp, msgspec.Struct) else {}
        tp = fields.get(part)
        args = [a for a in getattr(tp, "__args__", ()) if isinstance(a, type)
                and issubclass(a, msgspec.Struct)]
        tp = args[0] if args else tp
    if getattr(tp, "__origin__", None) is Literal:
        return f"{problem}; one of {', '.join(map(str, tp.__args__))}"
    return problem


def _fill_preset(data: dict[str, Any]) -> dict[str, Any]:
    """``channel.preset``'s values under the channel keys not given (raw table)."""
    ch = data.get("channel")
    if not isinstance(ch, dict) or not isinstance(ch.get("preset"), str):
        return data
    preset = PRESETS.get(ch["preset"])
    if preset is None:
        raise ScenarioError("channel.preset", f"unknown preset {ch['preset']!r}; one of "
                            f"{', '.join(PRESETS)}")
    return {**data, "channel": {**preset, **ch}}


def _check_channel(c: Channel) -> None:
    air = 8.0 * c.max_packet_bytes / c.bitrate_bps
    if 0.0 < c.tdma_slot_s < air:
        raise ScenarioError("channel.tdma_slot_s", f"{c.tdma_slot_s} s is shorter than one "
                            f"packet's airtime ({c.max_packet_bytes} bytes at "
                            f"{c.bitrate_bps} bit/s = {air:.3f} s); 0 = automatic")


def from_dict(data: dict[str, Any]) -> Scenario:
    """Resolve the profile (:func:`resolve_profile`), validate a raw table (a
    ``[generate]`` section must have been expanded: :func:`shoal.scenario_io.from_raw`) and
    load the plugins it names (:func:`shoal.plugins.check`).  Raises :class:`ScenarioError`
    naming the key."""
    data = _fill_preset(resolve_profile(data))
    try:
        s = msgspec.convert(data, Scenario, strict=False)
    except msgspec.ValidationError as e:
        key, problem = _key_of(e)
        raise ScenarioError(key, _choices(key, problem)) from None
    _check_channel(s.channel)
    try:
        plugins.check(s)
    except plugins.LoadError as e:
        raise ScenarioError(e.key, e.problem) from None
    return s


def parse_value(text: str) -> Any:
    """A ``--set`` value: TOML syntax (``1.5``, ``true``, ``[1, 2]``, ``"x"``) or a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], sets: list[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with ``section.key=value`` overrides applied."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for item in sets:
        path, eq, value = item.partition("=")
        if not eq or not path.strip():
            raise ScenarioError(path.strip(), f"override {item!r} is not section.key=value")
        parts = path.strip().split(".")
        node = out
        for p in parts[:-1]:
            nxt = node.get(p)
            if nxt is None:
                nxt = node[p] = {}
            elif not isinstance(nxt, dict):
                raise ScenarioError(path, f"'{p}' is not a section")
            else:
                nxt = node[p] = dict(nxt)
            node = nxt
        node[parts[-1]] = parse_value(value.strip())
    return out


def loads(text: str, sets: list[str] = ()) -> Scenario:
    """Parse TOML scenario text, apply overrides, validate."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError("", f"not valid TOML: {e}") from None
    return from_dict(apply_overrides(data, list(sets)))


def to_dict(s: Scenario) -> dict[str, Any]:
    """The full scenario with every default filled in (JSON-able; echoed in summary.json)."""
    return msgspec.to_builtins(s)


def rtf_cap(s: Scenario) -> float:
    """``run.rtf`` as a number (``inf`` for "max")."""
    return math.inf if s.run.rtf == "max" else float(s.run.rtf)


def reaction_steps(s: Scenario) -> int:
    """``vehicle.reaction_s`` in world steps (at least one: an action computed from a
    step's inputs takes effect at a later step)."""
    return max(1, math.ceil(s.vehicle.reaction_s / s.world.dt - 1e-9))


def settle_time(s: Scenario) -> float:
    """When the last fault has healed (0 without faults): a kill or restart when applied,
    a fault with a duration at its end."""
    return max((f.at_s + (f.duration_s or 0.0) for f in s.faults), default=0.0)


def eps_tr(s: Scenario) -> float:
    return s.strategy.eps_tr_frac * s.pattern.d_e


def phi_e(s: Scenario) -> float:
    return math.radians(s.pattern.phi_e_deg)
