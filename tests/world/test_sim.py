"""The sans-IO World: determinism, hostile input, truth, sensing cadence, camera latency, faults."""

import math

import msgspec
import numpy as np
import pytest

from shoal import keys, scenario, wire
from shoal.world.camera import MAX_PENDING
from shoal.world.sim import World

SCENE = """
name = "sim"
seed = {seed}
[swarm]
count = 6
spawn = {{ area = [[-6.0, -6.0], [6.0, 6.0]], min_separation = 1.5 }}
[channel]
loss = 0.3
duplicate_p = 0.1
reorder_p = 0.2
[[obstacles]]
circle = {{ center = [0.0, 0.0], radius = 1.0 }}
[[faults]]
at_s = 2.0
kind = "partition"
groups = [[1, 2], [3, 4, 5, 6]]
duration_s = 3.0
[[faults]]
at_s = 1.0
kind = "blackout"
vehicle = 2
duration_s = 2.0
"""


def make(seed=3, sets=()):
    return scenario.loads(SCENE.format(seed=seed), list(sets))


def cmd(vid, seq, action, t=0.0, src=None):
    return wire.encode(wire.Cmd(src=vid if src is None else src, seq=seq, t=t, action=action))


def tx(vid, seq, dst=0, payload=b"hi", t=0.0):
    return wire.encode(wire.Tx(src=vid, dst=dst, seq=seq, t=t, payload=payload))


def scripted_run(s, steps=200):
    """Drive a World with a fixed handle() script; return every (key, encoded msg) per step."""
    w = World(s, "det")
    trace = []
    for i in range(steps):
        if i % 20 == 0:
            for vid in range(1, 7):
                w.handle(vid, "cmd", cmd(vid, i, wire.Frame(), w.t))
                w.handle(vid, "tx", tx(vid, i, dst=0 if vid % 2 else 1, t=w.t))
        if i == 5:
            for vid in range(1, 7):
                w.handle(vid, "cmd", cmd(vid, 1000 + vid, wire.Go(distance_m=2.0,
                                                                  heading_deg=60.0 * vid)))
        if i == 50:
            w.handle(3, "cmd", cmd(3, 2000, wire.TurnTo(heading_deg=200.0)))
        trace.append([(k, wire.encode(m)) for k, m in w.step()])
    return w, trace


def test_same_scenario_and_inputs_give_identical_outputs_bit_for_bit():
    w1, a = scripted_run(make())
    w2, b = scripted_run(make())
    assert a == b
    r1, r2 = w1.report(), w2.report()
    assert msgspec.json.encode(r1) == msgspec.json.encode(r2)
    # the trace is rich: frames, rx, truth, events all appear
    kinds = {wire.decode(m).__class__.__name__ for step in a for _, m in step}
    assert kinds == {"Sense", "Rx", "Truth", "Clock", "Event"}
    _, c = scripted_run(make(seed=4))
    assert c != a


def test_hostile_input_is_dropped_counted_and_never_raises():
    w = World(make(), "r")
    big = wire.encode(wire.Cmd(src=1, seq=1, t=0.0, action=wire.Stop())) + b"\0" * 70000
    bad_value = msgspec.msgpack.encode(
        {"k": "cmd", "src": 1, "seq": 1, "t": 0.0, "v": 1,
         "action": {"type": "go", "distance_m": -5.0, "heading_deg": 0.0}})
    inputs = [
        (1, "cmd", b"\xc1"),                                       # malformed msgpack
        (1, "cmd", big),                                           # oversize
        (1, "cmd", cmd(1, 1, wire.Go(distance_m=3.0, heading_deg=0.0), src=2)),  # spoofed
        (1, "cmd", bad_value),                                     # invalid
        (1, "cmd", tx(1, 1)),                                      # a Tx on the cmd key
        (99, "cmd", cmd(99, 1, wire.Stop())),                      # no such vehicle
        ("x", "cmd", b""),
        (1, "cmd", None),
        (1, "tx", b"\xc1"),
        (2, "tx", tx(3, 1)),                                       # spoofed Tx
        (1, "status", b"whatever"),
    ]
    before = w.physics.pos.copy()
    for vid, kind, data in inputs:
        w.handle(vid, kind, data)
    for _ in range(40):
        w.step()
    assert np.allclose(w.physics.pos, before, atol=1e-3)   # no bad cmd took effect
    assert w.drops["cmd"] == {"malformed": 3, "oversize": 1, "spoofed": 1, "invalid": 3}
    assert w.drops["tx"] == {"malformed": 1, "spoofed": 1}
    assert w.drops["status"] == {"unexpected": 1}
    assert w.accepted == {"cmd": 0, "tx": 0}
    rep = w.report()
    acc = rep["traffic"]
    assert acc["packets_dropped"].get("malformed") == 1 and acc["packets_dropped"]["spoofed"] == 1
    assert acc["packets_sent"] == acc["packets_delivered"] + sum(acc["packets_dropped"].values())
    assert rep["drops"]["cmd"]["malformed"] == 3


def test_a_go_moves_the_hull_in_truth_and_the_sense_reports_done():
    w = World(make(sets=["noise.move_frac=0.0", "noise.compass_bias_deg=0.0"]), "r")
    start = w.initial[0]
    w.handle(1, "cmd", cmd(1, 7, wire.Go(distance_m=2.5, heading_deg=45.0)))
    truth, done = [], None
    while w.t < 30.0 and done is None:
        for key, m in w.step():
            if key == keys.world("r", "truth"):
                truth.append(m)
            if key == keys.agent("r", 1, "sense") and m.autopilot.state in ("done", "blocked"):
                done = m.autopilot
    assert done is not None and done.seq == 7 and done.state == "done"
    end = truth[-1].poses[0]
    moved = math.hypot(end.x - start.x, end.y - start.y)
    assert moved == pytest.approx(2.5, abs=0.05)
    assert math.degrees(math.atan2(end.y - start.y, end.x - start.x)) == pytest.approx(45.0, abs=1)
    gaps = np.diff([t.t for t in truth])
    assert np.allclose(gaps, 1.0 / w.s.world.truth_hz)
    assert all(p.id == i + 1 for t in truth for i, p in enumerate(t.poses))


def test_frames_arrive_after_the_latency_and_respect_the_frame_interval():
    s = make(sets=["camera.latency_s=0.3", "camera.frame_interval_s=0.5"])
    w = World(s, "r")
    for _ in range(3):
        w.step()
    t0 = w.t
    for seq in (1, 2, 3):
        w.handle(4, "cmd", cmd(4, seq, wire.Frame(), w.t))
    got = []
    while w.t < t0 + 3.0:
        for key, m in w.step():
            if key == keys.agent("r", 4, "sense") and m.frame is not None:
                got.append((m.t, m.frame))
    assert [f.seq for _, f in got] == [1, 2, 3]
    taken = [f.t_taken for _, f in got]
    assert taken[0] == pytest.approx(t0)
    assert np.all(np.diff(taken) >= 0.5 - 1e-9)
    for t, f in got:
        assert t >= f.t_taken + 0.3 - 1e-9 and t < f.t_taken + 0.3 + s.world.dt + 1e-9
    assert w.report()["camera"]["frames"] == 3


def test_sense_cadence_and_odometry_sum_to_the_displacement_in_the_compass_frame():
    bias = 10.0
    s = make(sets=["noise.move_frac=0.0", "noise.odom_frac=0.0", f"noise.compass_bias_deg={bias}"])
    w = World(s, "r")
    start = w.physics.pos[1].copy()
    w.handle(2, "cmd", cmd(2, 1, wire.Go(distance_m=3.0, heading_deg=0.0)))
    senses, odom = 0, np.zeros(2)
    while w.t < 20.0 - 1e-9:   # the Go is over well before: no motion left unread
        for key, m in w.step():
            if key == keys.agent("r", 2, "sense"):
                senses += 1
                odom += m.odom
    assert w.autopilot.state[1] == "done"
    assert senses >= 20.0 * s.world.sense_hz
    assert senses <= 20.0 * s.world.sense_hz + 4      # + autopilot state changes
    b = math.radians(bias)
    true = w.physics.pos[1] - start
    expect = np.array([[math.cos(b), -math.sin(b)], [math.sin(b), math.cos(b)]]) @ true
    assert odom == pytest.approx(expect, abs=1e-4)   # station keeping creeps by microns
    # the firmware steers by the biased compass: true track is 0 - bias
    assert math.degrees(math.atan2(true[1], true[0])) == pytest.approx(-bias, abs=0.5)


def test_faults_scheduled_and_injected_and_bad_ones_counted():
    w = World(make(), "r")
    events = []
    while w.t < 2.5:
        events += [m for k, m in w.step() if k == keys.world("r", "event")]
    assert [(e.kind, e.detail["kind"], e.t) for e in events] == [
        ("fault", "blackout", 1.0), ("fault", "partition", 2.0)]
    assert [f["kind"] for f in w.faults_applied] == ["blackout", "partition"]
    w.apply_fault({"kind": "compass-bias", "vehicle": 1, "value": 30.0})
    assert w.compass.bias[0] == pytest.approx(30.0)
    w.apply_fault({"kind": "kill", "vehicle": 1})
    w.apply_fault({"kind": "blackout", "vehicle": 40, "duration_s": 1.0})
    w.apply_fault({"kind": "nonsense"})
    w.apply_fault("not a dict")
    w.apply_fault({"kind": "swizzle", "duration_s": 5.0, "value": 40})  # 40 of 6: refused
    assert w.drops["fault"] == {"not_world": 1, "invalid": 4}
    out = w.step()
    assert [m.kind for k, m in out if k == keys.world("r", "event")] == \
        ["fault"] + ["fault-rejected"] * 4
    assert w.report()["faults"][-1] == {"t": pytest.approx(2.5), "kind": "compass-bias",
                                        "vehicle": 1, "one_way": False, "value": 30.0}


def test_blackout_frames_fail_until_the_fault_ends_and_frame_floods_are_refused():
    s = make(sets=["camera.dropout=0.0", "camera.frame_interval_s=0.0"])
    w = World(s, "r")
    result = {}
    for at in (0.5, 1.5, 2.9, 3.1):   # scenario: vehicle 2 blacked out from 1.0 s for 2.0 s
        while w.t < at - 1e-9:
            for key, m in w.step():
                if key == keys.agent("r", 2, "sense") and m.frame is not None:
                    result[m.frame.seq] = m.frame.ok
        w.handle(2, "cmd", cmd(2, int(at * 10), wire.Frame(), w.t))
    for _ in range(10):
        for key, m in w.step():
            if key == keys.agent("r", 2, "sense") and m.frame is not None:
                result[m.frame.seq] = m.frame.ok
    assert result == {5: True, 15: False, 29: False, 31: True}
    for i in range(MAX_PENDING + 10):
        w.handle(3, "cmd", cmd(3, 100 + i, wire.Frame(), w.t))
    assert w.drops["cmd"] == {"frame_queue_full": 10}


LONE = """
name = "lone"
seed = 2
[swarm]
count = 2
positions = [[0.0, 0.0, 0.0], [0.0, 4.0, 90.0]]
"""


@pytest.mark.parametrize("lost", [False, True])
def test_a_vehicle_whose_process_vanished_is_held_by_its_failsafe(lost):
    """A killed vehicle's firmware stops its leg and holds (lost-link failsafe) instead of
    driving the rest of its last Go blind; the control run drives the whole leg."""
    w = World(scenario.loads(LONE, ["noise.move_frac=0.0"]), "r")
    w.handle(1, "cmd", cmd(1, 3, wire.Go(distance_m=6.0, heading_deg=0.0)))
    x0 = float(w.physics.pos[0, 0])
    while float(w.physics.pos[0, 0]) - x0 < 1.5 and w.t < 30.0:
        w.step()
    at_loss = float(w.physics.pos[0, 0])
    if lost:
        w.link_lost(1)
        w.link_lost(99)  # an id the world does not know: ignored
    events, last = [], None
    while w.t < 40.0:
        for key, m in w.step():
            if key == keys.world("r", "event"):
                events.append(m)
            if key == keys.agent("r", 1, "sense") and m.autopilot is not None:
                last = m.autopilot
    moved = float(w.physics.pos[0, 0]) - at_loss
    if lost:
        assert moved < 0.5 and (last.state, last.reason) == ("stopped", "link-lost")
        assert [e.detail for e in events if e.kind == "failsafe"] == [
            {"vehicle": 1, "reason": "link-lost"}]
    else:
        assert moved > 4.0 and last.state == "done"
        assert not [e for e in events if e.kind == "failsafe"]
