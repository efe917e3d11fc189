"""The agent adapter hands its vehicle a world step only once everything of it is here.

Senses, Rx and the world's Step marks travel on three keys, so they may arrive in any
interleaving (each key keeps its own order).  Whatever the interleaving, the vehicle must
see the same sequence: a step's Senses, then its receptions, handled when its Step is
complete, with an Ack after it; a bad or misaddressed message is dropped and counted.
Fakes stand in for zenoh (no network)."""

from types import SimpleNamespace

import numpy as np
import pytest

from shoal import scenario as sc
from shoal import wire
from shoal.agents.process import Agent

SCEN = sc.loads("""
name = "order"
seed = 1
[swarm]
count = 3
positions = [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 3.0, 0.0]]
""")


class FakeSession:
    def __init__(self):
        self.subs, self.puts = {}, []

    def declare_publisher(self, key, **_):
        return SimpleNamespace(put=lambda data, key=key: self.puts.append((key, data)))

    def declare_subscriber(self, key, callback):
        self.subs[key] = callback
        return SimpleNamespace(undeclare=lambda: None)

    def liveliness(self):
        return SimpleNamespace(declare_token=lambda key: SimpleNamespace(undeclare=lambda: None))


FAKE_ZENOH = SimpleNamespace(handlers=SimpleNamespace(FifoChannel=lambda n: None),
                             CongestionControl=SimpleNamespace(BLOCK=1, DROP=2))


def sample(data):
    return SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: data))


def streams(n_steps=10, seed=0):
    """Per key, in order: the world's messages to vehicle 2 over ``n_steps`` steps."""
    rng = np.random.default_rng(seed)
    sense, rx, step = [], [], []
    ns = nr = 0
    for j in range(1, n_steps + 1):
        t = j * 0.05
        for _ in range(rng.integers(0, 3)):
            sense.append(wire.encode(wire.Sense(dst=2, t=t, compass_deg=0.0)))
            ns += 1
        for _ in range(rng.integers(0, 3)):
            nr += 1
            rx.append(wire.encode(wire.Rx(dst=2, src=1, pid=nr, t_sent=t - 0.04, t=t - 0.01,
                                          payload=b"x")))
        step.append(wire.encode(wire.Step(dst=2, step=j, t=t, senses=ns, rxs=nr)))
    return {"sense": sense, "rx": rx, "step": step}


def run_agent(order_seed: int, junk: bool = False):
    session = FakeSession()
    agent = Agent(FAKE_ZENOH, session, "order", 2, SCEN)
    seen = []

    def handle(ev, now):
        msg = getattr(ev, "sense", None) or getattr(ev, "rx", None)
        seen.append((type(ev).__name__, round(now, 6), None if msg is None else msg.t))
        return []

    agent.vehicle.handle = handle
    queues = {k: list(v) for k, v in streams().items()}
    if junk:
        queues["sense"].insert(2, b"\x00junk")
        queues["rx"].insert(1, wire.encode(wire.Rx(dst=3, src=1, pid=99, t_sent=0.0, t=0.01,
                                                   payload=b"x")))
    cb = {k: next(c for key, c in session.subs.items() if key.endswith("/" + k))
          for k in queues}
    rng = np.random.default_rng(order_seed)
    while any(queues.values()):  # a random interleaving; each key in its own order
        k = rng.choice([k for k, q in queues.items() if q])
        cb[k](sample(queues[k].pop(0)))
        if rng.random() < 0.3:
            agent.poll()
    agent.poll()
    acks = [wire.decode(d, wire.Ack) for key, d in session.puts if key.endswith("/ack")]
    return agent, seen, acks


@pytest.mark.parametrize("order_seed", [0, 1, 2, 3])
def test_every_interleaving_gives_the_vehicle_the_same_steps(order_seed):
    _, reference, ref_acks = run_agent(order_seed=100)
    agent, seen, acks = run_agent(order_seed)
    assert seen == reference
    assert [a.step for a in acks] == list(range(1, 11)) == [a.step for a in ref_acks]
    assert seen[0][0] == "SenseEvent" and seen[1][0] == "Start"  # the compass, then power on


def test_bad_and_misaddressed_messages_are_dropped_and_counted():
    agent, seen, acks = run_agent(order_seed=5, junk=True)
    _, reference, _ = run_agent(order_seed=5)
    assert agent.host.drops == {"rx_misaddressed": 1, "sense_invalid": 1}
    assert seen == reference and len(acks) == 10  # the counts of the Steps still hold
