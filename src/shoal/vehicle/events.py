"""What goes into and comes out of :meth:`shoal.vehicle.machine.Vehicle.handle` (sans-IO).

Events are decoded bus messages and timer ticks; actions are what the adapter (the Zenoh
agent process, or the in-memory harness) must do: send a command to the world, hand a
packet to the acoustic modem, publish telemetry, arm a timer.  All are small frozen values.
"""

from dataclasses import dataclass

from shoal import wire


# ------------------------------------------------------------------------ events
@dataclass(frozen=True, slots=True)
class Start:
    """The vehicle is powered on (the adapter sends it with the first sim time it knows)."""


@dataclass(frozen=True, slots=True)
class SenseEvent:
    sense: wire.Sense


@dataclass(frozen=True, slots=True)
class RxEvent:
    rx: wire.Rx


@dataclass(frozen=True, slots=True)
class RxBatch:
    """Several receptions at once, in arrival order (``Rx.t`` non-decreasing): handled as
    the same ``RxEvent`` s one after another, each at its own ``Rx.t``, except that the
    actions come back together and the send queue is emptied once, at the end.  The
    in-process runner hands a vehicle everything it received in one world step this way
    (at 1 000 vehicles a step brings each one hundreds of packets)."""

    rxs: tuple[wire.Rx, ...]


@dataclass(frozen=True, slots=True)
class TimerEvent:
    name: str


Event = Start | SenseEvent | RxEvent | RxBatch | TimerEvent


# ------------------------------------------------------------------------ actions
@dataclass(frozen=True, slots=True)
class SendCmd:
    """Publish this command on the vehicle's own ``cmd`` key."""

    cmd: wire.Cmd


@dataclass(frozen=True, slots=True)
class Transmit:
    """Hand ``payload`` to the acoustic modem (``dst`` 0 = broadcast)."""

    dst: int
    payload: bytes


@dataclass(frozen=True, slots=True)
class Publish:
    """Publish telemetry on the vehicle's own ``status`` key."""

    status: wire.Status


@dataclass(frozen=True, slots=True)
class SetTimer:
    """Deliver ``TimerEvent(name)`` once sim time reaches ``at``; re-setting a name replaces
    its deadline (there is one pending deadline per name)."""

    name: str
    at: float


Action = SendCmd | Transmit | Publish | SetTimer
