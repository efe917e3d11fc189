"""Bus messages: versioned, typed, immutable msgspec structs encoded as msgpack.

Every message that crosses Zenoh is one of the structs below.  Decoding is strict: a
payload that is too large, does not decode, carries an unknown version, a non-finite or
out-of-range number, or names the wrong sender raises :class:`WireError` with a short
``reason`` that adapters count as a drop.  Nothing here is ever fatal to a process.

Angles are degrees, compass convention of the simulation: 0 deg = +x, counter-clockwise
positive (mathematical), so a compass-aligned frame is the world frame up to the
compass error.  Lengths are metres, times are simulated seconds.
"""

from typing import Annotated, Literal

import msgspec

from .ids import VehicleId

WIRE_VERSION = 1
#: hard cap on any bus payload (a camera frame with obstacle points is the largest)
MAX_BUS_BYTES = 65536

Version = Literal[1]
Vid = Annotated[int, msgspec.Meta(ge=0, le=1_000_000)]
Seq = Annotated[int, msgspec.Meta(ge=0, le=2**62)]
Time = Annotated[float, msgspec.Meta(ge=0.0, le=1e9)]
Angle = Annotated[float, msgspec.Meta(ge=-1e4, le=1e4)]
Coord = Annotated[float, msgspec.Meta(ge=-1e6, le=1e6)]
Dist = Annotated[float, msgspec.Meta(ge=0.0, le=1e6)]
Name = Annotated[str, msgspec.Meta(max_length=64)]
Text = Annotated[str, msgspec.Meta(max_length=512)]
Payload = Annotated[bytes, msgspec.Meta(max_length=4096)]


class _Msg(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag_field="k"):
    pass


# ---------------------------------------------------------------- vehicle -> world (cmd)
class TurnTo(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag="turn"):
    """Turn in place to a compass heading."""

    heading_deg: Angle


class Go(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag="go"):
    """Go ``distance_m`` along compass heading ``heading_deg``, dead-reckoned by the autopilot."""

    distance_m: Dist
    heading_deg: Angle


class Stop(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag="stop"):
    """Stop and hold."""


class Frame(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag="frame"):
    """Take one camera frame at the current heading."""


Action = TurnTo | Go | Stop | Frame


class Cmd(_Msg, tag="cmd"):
    src: Vid
    seq: Seq
    t: Time
    action: Action
    v: Version = 1


# ---------------------------------------------------------------- world -> vehicle (sense)
class Autopilot(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """State of the motion primitive with command number ``seq``."""

    seq: Seq
    state: Literal["idle", "running", "done", "blocked", "stopped"]
    travelled_m: Dist = 0.0
    reason: Name = ""


class Detection(msgspec.Struct, frozen=True, forbid_unknown_fields=True, array_like=True):
    """A neighbour seen in a frame: its id and relative position (compass-aligned frame)."""

    id: Vid
    x: Coord
    y: Coord


class CameraFrame(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The result of the ``Frame`` command number ``seq``.

    ``ok`` is false for a dropped frame (dropout, blackout): the pipeline knows it failed.
    ``obstacles`` are obstacle surface points in view, relative, compass-aligned frame.
    """

    seq: Seq
    t_taken: Time
    heading_deg: Angle
    ok: bool
    neighbours: tuple[Detection, ...] = ()
    obstacles: tuple[tuple[Coord, Coord], ...] = ()


class Sense(_Msg, tag="sense"):
    """Periodic and event-driven sensor data for vehicle ``dst``.

    ``odom`` is the displacement (dx, dy) measured since the previous Sense, in the
    compass-aligned frame, noisy.  Never a global position.
    """

    dst: Vid
    t: Time
    compass_deg: Angle
    odom: tuple[Coord, Coord] = (0.0, 0.0)
    autopilot: Autopilot | None = None
    frame: CameraFrame | None = None
    v: Version = 1


# ---------------------------------------------------------------- acoustic channel
class Tx(_Msg, tag="tx"):
    """An acoustic packet handed to the modem.  ``dst`` 0 = broadcast."""

    src: Vid
    dst: Vid
    seq: Seq
    t: Time
    payload: Payload
    v: Version = 1


class Rx(_Msg, tag="rx"):
    """A delivered acoustic packet. ``pid`` is the world's id of the transmission."""

    dst: Vid
    src: Vid
    pid: Seq
    t_sent: Time
    t: Time
    payload: Payload
    v: Version = 1


# ---------------------------------------------------------------- telemetry
class Status(_Msg, tag="status"):
    """Vehicle telemetry for the recorder and the launcher (never read by vehicles).

    ``slot`` and ``axis_deg`` are in the plan's common frame (origin at the lowest member
    id's position when the tables were taken, compass-aligned axes); ``members`` the
    vehicles of the plan of ``epoch``; ``phase`` one of scan, share, plan, transit, adwcc,
    arrived, lost (and rejoin, consensus).  ``coord`` is the epoch's coordinator (an epoch
    is the pair (``epoch``, ``coord``): two sides of a partition may both open number n).
    """

    src: Vid
    t: Time
    phase: Name
    epoch: Seq = 0
    coord: Vid = 0
    digest: Name = ""
    ord: int | None = None
    slot: tuple[Coord, Coord] | None = None
    axis_deg: Angle | None = None
    members: tuple[Vid, ...] = ()
    lost: tuple[Vid, ...] = ()
    hampered: bool = False
    escapes: Seq = 0
    loops: Seq = 0
    lag_ms: Dist = 0.0
    counters: dict[Name, Seq] = {}
    note: Text = ""
    v: Version = 1


class Clock(_Msg, tag="clock"):
    """``limit``: what held the world back since the last Clock (docs/sync.md): "world"
    (stepping), "rtf cap", "vehicle N", "recorder", "" (in-process)."""

    t: Time
    step: Seq
    rtf: Dist
    limit: Name = ""
    v: Version = 1


class Pose(msgspec.Struct, frozen=True, forbid_unknown_fields=True, array_like=True):
    id: Vid
    x: Coord
    y: Coord
    heading_deg: Angle


class Truth(_Msg, tag="truth"):
    """Ground-truth poses (recorder and launcher only). ``contacts``: (a, b, rel. speed)."""

    t: Time
    poses: tuple[Pose, ...]
    contacts: tuple[tuple[Vid, Vid, Dist], ...] = ()
    v: Version = 1


EventValue = str | int | float | bool | list | None


class Event(_Msg, tag="event"):
    """Something the record must show: a fault applied, a process vanished, a drop burst."""

    t: Time
    kind: Name
    detail: dict[Name, EventValue] = {}
    v: Version = 1


class Ctl(_Msg, tag="ctl"):
    """Launcher -> world: ``start`` the clock, ``stop``, or apply a ``fault`` now."""

    cmd: Literal["start", "stop", "fault"]
    fault: dict[Name, EventValue] | None = None
    v: Version = 1


# ---------------------------------------------------------------- the sim-time barrier
class Step(_Msg, tag="step"):
    """World -> vehicle ``dst``: world step ``step`` (sim time ``t``) is over for you.

    ``senses`` and ``rxs`` count every Sense and Rx the world has published to ``dst`` up to
    and including this step (they travel on other keys, so the vehicle waits until it has
    that many before it handles the step).  Sent only for steps that brought ``dst``
    something or at which one of its timers is due (docs/sync.md)."""

    dst: Vid
    step: Seq
    t: Time
    senses: Seq
    rxs: Seq
    v: Version = 1


class Ack(_Msg, tag="ack"):
    """Vehicle ``src`` -> world: every input up to world step ``step`` is handled.

    ``cmds`` / ``txs`` count the Cmd and Tx it has published since it started (the world
    waits for them before it applies that step's outputs); ``timer`` is its earliest
    pending timer deadline (None: none); ``status`` its latest Status if the step made one
    (the world's completion check reads it)."""

    src: Vid
    step: Seq
    cmds: Seq
    txs: Seq
    timer: Time | None = None
    status: Status | None = None
    v: Version = 1


class Busy(_Msg, tag="busy"):
    """Vehicle ``src`` -> world, about once a wall second from a thread beside the one
    that drives the vehicle: "my process runs"; ``handled`` is the last step it
    acknowledged, ``working`` the step it is handling now (0: none, it waits for input).

    The world reads it only to tell a slow vehicle from a hung one (docs/sync.md "Hangs"):
    it changes no sim-time quantity and is not recorded."""

    src: Vid
    handled: Seq
    working: Seq = 0
    v: Version = 1


class Waiting(_Msg, tag="waiting"):
    """World -> launcher, at most about once a wall second while the barrier holds state
    ``step`` (sim time ``t``) back: ``busy`` are the vehicles it waits for that say they
    are busy (docs/sync.md "Hangs").  The launcher's watchdog (``--stall-timeout``) takes
    it as a sign of life of a world whose clock stands still.  Not recorded."""

    t: Time
    step: Seq
    busy: tuple[Vid, ...] = ()
    v: Version = 1


class Recorded(_Msg, tag="recorded"):
    """Recorder -> world: how many of the world's messages it has recorded (flow control:
    the world never runs more than a window ahead of the record)."""

    world_msgs: Seq
    v: Version = 1


Message = (Cmd | Sense | Tx | Rx | Status | Clock | Truth | Event | Ctl | Step | Ack | Busy | Waiting
           | Recorded)

_encoder = msgspec.msgpack.Encoder()
_decoders = {
    t: msgspec.msgpack.Decoder(t) for t in (Cmd, Sense, Tx, Rx, Status, Clock, Truth, Event, Ctl, Step, Ack,
              Busy, Waiting, Recorded)
}
_any = msgspec.msgpack.Decoder(Message)


class WireError(ValueError):
    """A message that must be dropped; ``reason`` is the counter name."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


def encode(msg: Message) -> bytes:
    return _encoder.encode(msg)


def decode(data: bytes | bytearray | memoryview, expect: type | None = None,
           limit: int = MAX_BUS_BYTES):
    """Decode one bus message, of type ``expect`` if given.  Raises :class:`WireError`."""
    if len(data) > limit:
        raise WireError("oversize", f"{len(data)} > {limit} bytes")
    try:
        dec = _decoders[expect] if expect is not None else _any
        return dec.decode(data)
    except msgspec.ValidationError as e:
        raise WireError("invalid", str(e)) from None
    except msgspec.DecodeError as e:
        raise WireError("malformed", str(e)) from None


def decode_from(data: bytes, expect: type, sender: VehicleId, field: str = "src"):
    """Decode and check that the message's ``field`` names ``sender`` (the key's id)."""
    msg = decode(data, expect)
    if getattr(msg, field) != sender:
        raise WireError("spoofed", f"{field}={getattr(msg, field)} on key of {sender}")
    return msg
