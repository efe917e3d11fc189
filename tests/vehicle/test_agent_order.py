"""The agent adapter hands its vehicle the queued messages of both inputs in sim-time order.

A stalled agent (SIGSTOP, a starved core) finds Senses and Rx queued in two FIFOs; handled
one FIFO after the other, the Senses would run its clock past every peer's queued heartbeat
and it would declare them lost.  Fakes stand in for zenoh (no network)."""

from types import SimpleNamespace

import numpy as np
import pytest
from shoal.agents.process import Agent

from shoal import scenario as sc
from shoal import wire

SCEN = sc.loads("""
name = "order"
seed = 1
[swarm]
count = 3
positions = [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 3.0, 0.0]]
""")


class Fifo:
    def __init__(self):
        self.items = []

    def try_recv(self):
        return self.items.pop(0) if self.items else None


class FakeSession:
    def __init__(self):
        self.subs, self.puts = {}, []

    def declare_publisher(self, key, **_):
        return SimpleNamespace(put=lambda data, key=key: self.puts.append((key, data)))

    def declare_subscriber(self, key, _handler):
        self.subs[key] = Fifo()
        return self.subs[key]

    def liveliness(self):
        return SimpleNamespace(declare_token=lambda key: SimpleNamespace(undeclare=lambda: None))


FAKE_ZENOH = SimpleNamespace(handlers=SimpleNamespace(FifoChannel=lambda n: None),
                             CongestionControl=SimpleNamespace(BLOCK=1, DROP=2))


def sample(msg):
    data = wire.encode(msg)
    return SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: data))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_queued_sense_and_rx_reach_the_vehicle_in_sim_time_order(seed):
    session = FakeSession()
    agent = Agent(FAKE_ZENOH, session, "order", 2, SCEN)
    seen = []
    def handle(ev, now):
        msg = getattr(ev, "sense", None) or getattr(ev, "rx", None)
        seen.append((type(ev).__name__, None if msg is None else msg.t))
        return []

    agent.vehicle.handle = handle
    rng = np.random.default_rng(seed)
    t_sense = np.sort(rng.uniform(0, 30, 12)).round(3)
    t_rx = np.sort(rng.uniform(0, 30, 8)).round(3)
    sense_q = next(q for k, q in session.subs.items() if k.endswith("/sense"))
    rx_q = next(q for k, q in session.subs.items() if k.endswith("/rx"))
    sense_q.items = [sample(wire.Sense(dst=2, t=float(t), compass_deg=0.0)) for t in t_sense]
    rx_q.items = [sample(wire.Rx(dst=2, src=1, pid=i + 1, t_sent=float(t) - 0.5, t=float(t),
                                 payload=b"x")) for i, t in enumerate(t_rx)]
    rx_q.items.insert(3, sample(wire.Rx(dst=3, src=1, pid=99, t_sent=1.0, t=2.0, payload=b"x")))
    junk = SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: b"\x00junk"))
    sense_q.items.insert(5, junk)
    assert agent.poll() == 12 + 8 + 2  # every message taken off the queues, bad ones too
    times = [t for kind, t in seen if kind in ("SenseEvent", "RxEvent")]
    assert times == sorted(times) and len(times) == 12 + 8
    assert seen[0][0] == "SenseEvent" and seen[1][0] == "Start"  # the compass, then power on
    assert agent.drops == {"rx_misaddressed": 1, "sense_invalid": 1}
    assert agent.received == 22
