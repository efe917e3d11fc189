"""Wire messages: round trips, strict decoding, every bad input becomes a counted WireError."""

import math

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal import wire

SAMPLES = [
    wire.Cmd(src=3, seq=7, t=1.5, action=wire.Go(2.0, 45.0)),
    wire.Cmd(src=1, seq=0, t=0.0, action=wire.TurnTo(-90.0)),
    wire.Cmd(src=1, seq=1, t=0.0, action=wire.Stop()),
    wire.Cmd(src=1, seq=2, t=0.0, action=wire.Frame()),
    wire.Sense(dst=2, t=3.0, compass_deg=10.0, odom=(0.1, -0.2),
               autopilot=wire.Autopilot(seq=7, state="done", travelled_m=2.0),
               frame=wire.CameraFrame(seq=2, t_taken=2.9, heading_deg=10.0, ok=True,
                                      neighbours=(wire.Detection(1, 2.0, 3.0),),
                                      obstacles=((1.0, 1.0), (1.5, 1.2)))),
    wire.Tx(src=4, dst=0, seq=1, t=2.0, payload=b"\x01\x02"),
    wire.Rx(dst=5, src=4, pid=9, t_sent=2.0, t=2.5, payload=b"\x01\x02"),
    wire.Status(src=4, t=9.0, phase="transit", epoch=1, ord=3, slot=(1.0, 2.0), axis_deg=30.0,
                members=(1, 2, 3, 4), counters={"tx": 3}),
    wire.Clock(t=1.0, step=20, rtf=19.5),
    wire.Truth(t=1.0, poses=(wire.Pose(1, 0.0, 0.0, 90.0),), contacts=((1, 2, 0.1),)),
    wire.Event(t=1.0, kind="fault", detail={"kind": "kill", "vehicle": 3}),
    wire.Ctl(cmd="start"),
]


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip_typed_and_untyped(msg):
    data = wire.encode(msg)
    assert wire.decode(data) == msg
    assert wire.decode(data, type(msg)) == msg


def test_wrong_type_is_invalid():
    data = wire.encode(SAMPLES[0])
    with pytest.raises(wire.WireError) as e:
        wire.decode(data, wire.Sense)
    assert e.value.reason == "invalid"


def test_spoofed_sender_rejected():
    data = wire.encode(wire.Cmd(src=3, seq=1, t=0.0, action=wire.Stop()))
    assert wire.decode_from(data, wire.Cmd, 3).src == 3
    with pytest.raises(wire.WireError) as e:
        wire.decode_from(data, wire.Cmd, 4)
    assert e.value.reason == "spoofed"


def test_oversize_rejected_before_decoding():
    with pytest.raises(wire.WireError) as e:
        wire.decode(b"\x00" * (wire.MAX_BUS_BYTES + 1))
    assert e.value.reason == "oversize"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e12])
def test_non_finite_or_huge_numbers_rejected(bad):
    raw = msgspec.msgpack.encode({"k": "cmd", "src": 1, "seq": 1, "t": 0.0,
                                  "action": {"k": "go", "distance_m": bad, "heading_deg": 0.0}})
    with pytest.raises(wire.WireError) as e:
        wire.decode(raw, wire.Cmd)
    assert e.value.reason == "invalid"


def test_unknown_version_and_unknown_field_rejected():
    ok = msgspec.msgpack.encode({"k": "clock", "t": 1.0, "step": 1, "rtf": 1.0, "v": 1})
    assert isinstance(wire.decode(ok), wire.Clock)
    for bad in ({"k": "clock", "t": 1.0, "step": 1, "rtf": 1.0, "v": 2},
                {"k": "clock", "t": 1.0, "step": 1, "rtf": 1.0, "extra": 0},
                {"k": "nope", "t": 1.0}):
        with pytest.raises(wire.WireError):
            wire.decode(msgspec.msgpack.encode(bad))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_never_escape_as_other_exceptions(data):
    try:
        wire.decode(data)
    except wire.WireError as e:
        assert e.reason in ("malformed", "invalid", "oversize")


@settings(max_examples=200, deadline=None)
@given(st.integers(0, len(SAMPLES) - 1), st.integers(0, 400), st.integers(0, 255))
def test_mutated_messages_decode_or_raise_wire_error(i, pos, byte):
    data = bytearray(wire.encode(SAMPLES[i]))
    data[pos % len(data)] = byte
    try:
        wire.decode(bytes(data))
    except wire.WireError:
        pass
    del data[pos % len(data):]
    try:
        wire.decode(bytes(data))
    except wire.WireError:
        pass


def test_messages_are_immutable():
    with pytest.raises(AttributeError):
        SAMPLES[0].seq = 9
