"""The driver's Sweep: turns through its headings one TurnTo at a time, keeps exactly one
Frame in flight all the way, and ends with every frame once the last turn is final."""

import numpy as np

from shoal import scenario, wire
from shoal.vehicle.driver import Driver
from shoal.vehicle.primitives import Sweep

SC = scenario.from_dict({"name": "d", "swarm": {"count": 2, "positions": [[0, 0, 0], [3, 0, 0]]}})


def run_sweep(heads, lose_turn_report=False):
    sent, out = [], {}

    def send(action):
        sent.append(action)
        return len(sent)

    def proc():
        out["frames"] = yield Sweep(tuple(heads))
        return "ok"

    d = Driver(SC, send, lambda at: None, lambda: np.zeros(2))
    d.run(proc(), lambda v: out.setdefault("done", v), 0.0)
    t, frames_served = 0.0, 0
    for _ in range(500):
        if "done" in out:
            break
        t += 0.2
        turn = max((k for k, a in enumerate(sent, 1) if isinstance(a, wire.TurnTo)), default=0)
        frame = max((k for k, a in enumerate(sent, 1) if isinstance(a, wire.Frame)), default=0)
        in_flight = [k for k, a in enumerate(sent, 1) if isinstance(a, wire.Frame)]
        assert len(in_flight) - frames_served <= 1 or lose_turn_report  # one at a time
        frames_served = len(in_flight)
        f = wire.CameraFrame(seq=frame, t_taken=t, heading_deg=0.0, ok=True)
        ap = None
        if int(t / 0.2) % 5 == 0 and not (lose_turn_report and turn == 2):
            ap = wire.Autopilot(seq=turn, state="done")
        d.on_sense(wire.Sense(dst=1, t=t, compass_deg=0.0, autopilot=ap, frame=f), t)
        if lose_turn_report and turn == 2 and "done" not in out:
            d.on_deadline(t + 100.0)
    return sent, out


def test_sweep_turns_through_every_heading_and_returns_the_frames():
    sent, out = run_sweep([115.0, 230.0, 345.0])
    assert out["done"] == "ok"
    turns = [a.heading_deg for a in sent if isinstance(a, wire.TurnTo)]
    assert turns == [115.0, 230.0, 345.0]
    n_frames = sum(isinstance(a, wire.Frame) for a in sent)
    assert len(out["frames"]) == n_frames >= 3  # every frame requested came back in the list
    assert not any(isinstance(a, (wire.Go, wire.Stop)) for a in sent)


def test_sweep_goes_on_when_a_turn_report_is_lost():
    sent, out = run_sweep([115.0, 230.0, 345.0], lose_turn_report=True)
    assert out["done"] == "ok"
    assert [a.heading_deg for a in sent if isinstance(a, wire.TurnTo)] == [115.0, 230.0, 345.0]


def test_empty_sweep_returns_at_once():
    sent, out = run_sweep([])
    assert out["done"] == "ok" and out["frames"] == [] and sent == []
