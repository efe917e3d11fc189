"""Zenoh key expressions (docs/design.md "Zenoh keys"); prefix ``shoal/<run>/``.

Both the world and the agents build keys only through these functions.
"""

from .ids import VehicleId

ROOT = "shoal"
AGENT_KINDS_OUT = ("cmd", "tx", "status")  # a vehicle publishes these
AGENT_KINDS_IN = ("sense", "rx")  # a vehicle subscribes to these
#: the sim-time barrier's keys (docs/sync.md): ``step`` world -> vehicle, ``ack`` vehicle ->
#: world, ``busy`` vehicle -> world (its process runs: a slow vehicle is not a hung one);
#: control traffic, not recorded
SYNC_KIND_IN, SYNC_KIND_OUT, SYNC_KIND_BUSY = "step", "ack", "busy"
SYNC_KINDS = (SYNC_KIND_IN, SYNC_KIND_OUT, SYNC_KIND_BUSY)
#: what a vehicle publishes on the barrier's keys
SYNC_KINDS_OUT = (SYNC_KIND_OUT, SYNC_KIND_BUSY)


def prefix(run: str) -> str:
    if not run or "/" in run or "*" in run or "$" in run or "#" in run or "?" in run:
        raise ValueError(f"run name {run!r} must be a non-empty single key chunk")
    return f"{ROOT}/{run}"


def agent(run: str, vid: VehicleId, kind: str) -> str:
    """``shoal/<run>/agent/<id>/<kind>``, kind in cmd|sense|tx|rx|status."""
    if kind not in AGENT_KINDS_OUT + AGENT_KINDS_IN + SYNC_KINDS:
        raise ValueError(f"unknown agent key kind {kind!r}")
    return f"{prefix(run)}/agent/{int(vid)}/{kind}"


def agent_wildcard(run: str, kind: str) -> str:
    """``shoal/<run>/agent/*/<kind>`` — what the world subscribes to."""
    return f"{prefix(run)}/agent/*/{kind}"


def parse_agent(key: str) -> tuple[VehicleId, str] | None:
    """(id, kind) of an agent key, or None if ``key`` is not one."""
    parts = str(key).split("/")
    if len(parts) != 5 or parts[0] != ROOT or parts[2] != "agent":
        return None
    try:
        vid = int(parts[3])
    except ValueError:
        return None
    if vid <= 0 or parts[4] not in AGENT_KINDS_OUT + AGENT_KINDS_IN:
        return None
    return VehicleId(vid), parts[4]


def sync(run: str, vid: VehicleId, kind: str) -> str:
    """``shoal/<run>/agent/<id>/<kind>`` for the barrier's kinds (step, ack, busy)."""
    if kind not in SYNC_KINDS:
        raise ValueError(f"unknown sync key kind {kind!r}")
    return f"{prefix(run)}/agent/{int(vid)}/{kind}"


def parse_sync(key: str) -> tuple[VehicleId, str] | None:
    """(id, kind) of a barrier key (``agent/<id>/step|ack|busy``), or None."""
    parts = str(key).split("/")
    if len(parts) != 5 or parts[0] != ROOT or parts[2] != "agent" \
            or parts[4] not in SYNC_KINDS or not parts[3].isdigit():
        return None
    vid = int(parts[3])
    return (VehicleId(vid), parts[4]) if vid > 0 else None


def world(run: str, kind: str) -> str:
    """``shoal/<run>/world/<kind>``: clock, truth, event (faults, vanished processes)."""
    if kind not in ("clock", "truth", "event"):
        raise ValueError(f"unknown world key kind {kind!r}")
    return f"{prefix(run)}/world/{kind}"


def recorded(run: str) -> str:
    """``shoal/<run>/sync/recorded``: the recorder's progress (launcher -> world)."""
    return f"{prefix(run)}/sync/recorded"


def waiting(run: str) -> str:
    """``shoal/<run>/sync/waiting``: the world's "I wait for busy vehicles" (world ->
    launcher; barrier traffic, not recorded)."""
    return f"{prefix(run)}/sync/waiting"


def ctl(run: str) -> str:
    """``shoal/<run>/ctl``: launcher -> world control (start, stop, faults)."""
    return f"{prefix(run)}/ctl"


def alive(run: str, who: str) -> str:
    """Liveliness token key: who = "world", "recorder" or "agent/<id>"."""
    return f"{prefix(run)}/alive/{who}"


def everything(run: str) -> str:
    return f"{prefix(run)}/**"
