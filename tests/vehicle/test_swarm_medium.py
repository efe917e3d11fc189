"""The protocol on one shared medium (docs/channel.md "The shared medium", "MAC"): digest
agreement, identical plans and the traffic identity hold when packets collide and modems
are half-duplex; TDMA never collides in a fully connected swarm."""

import sys
from pathlib import Path

import pytest

from shoal.vehicle.mac import Tdma, make_mac, slot_s

sys.path.insert(0, str(Path(__file__).parent))
from harness import Harness  # noqa: E402
from test_swarm import ALGO, assert_safe, make, planned_same_epoch  # noqa: E402


def agree(n, seed, **channel):
    sc, poses = make(n, seed, channel={"collisions": "overlap", **channel})
    h = Harness(sc, poses, seed=seed, algo=ALGO)
    h.run(900, stop=planned_same_epoch)
    assert planned_same_epoch(h), h.phases()
    assert_safe(h)
    assert len({h.vehicles[v].plan.digest for v in h.ids}) == 1
    assert sorted(h.vehicles[v].plan.ord_of[v] for v in h.ids) == list(range(n))
    acc = h.channel.accounting()
    assert acc["packets_sent"] == (acc["packets_delivered"] + sum(acc["packets_dropped"].values())
                                   + acc["in_flight"])
    return acc["packets_dropped"]


def test_agreement_under_collisions_csma_over_10_seeds():
    """CSMA's carrier sense misses what is still travelling: packets collide, and the
    protocol's heartbeats and repairs still bring every vehicle to the same plan."""
    hit = [agree(6, seed, mac="csma", loss=0.2) for seed in range(10)]
    collided = [d.get("collision", 0) + d.get("half_duplex", 0) for d in hit]
    assert sum(c > 0 for c in collided) >= 5, collided


@pytest.mark.parametrize("seed", range(10))
def test_tdma_never_collides_in_a_fully_connected_swarm(seed):
    dropped = agree(6, seed, loss=0.2)  # mac "auto" = tdma on the shared medium
    assert dropped.get("collision", 0) == 0 and dropped.get("half_duplex", 0) == 0
    assert dropped.get("loss", 0) > 0


def test_tdma_releases_only_inside_the_own_slot():
    sc, _ = make(6, 0, channel={"collisions": "overlap"})
    mac = make_mac(3, sc)
    assert isinstance(mac, Tdma) and mac.index == 2
    slot, air = slot_s(sc), 8 * 64 / 500.0
    assert slot == pytest.approx(air + 100.0 / 1500.0 + sc.world.dt + 1e-3)
    for now in [0.0, 0.3, 2.0, 2.5, 3.4, 6.9, 7.0, 40.123]:
        for a in (air, air / 3):
            t = mac.release_at(now, a)
            assert t >= now
            k = (t - mac.index * slot) / mac.frame
            start = round(k) * mac.frame + mac.index * slot if abs(k - round(k)) < 1e-9 else \
                (k // 1) * mac.frame + mac.index * slot
            assert start - 1e-9 <= t and t + a + min(100 / 1500, slot - a) <= start + slot + 1e-9
            assert t - now < mac.frame + slot  # never more than a frame away


def test_aloha_backoff_comes_from_the_vehicles_mac_stream():
    sc, _ = make(6, 4, channel={"mac": "aloha", "collisions": "overlap"})
    a, b = make_mac(2, sc), make_mac(2, sc)
    c = make_mac(3, sc)
    ta = [a.release_at(10.0, 1.0) for _ in range(3)]
    assert ta[0] == ta[1] == ta[2] > 10.0  # drawn once per packet
    a.sent(ta[0])
    b.release_at(10.0, 1.0)
    b.sent(ta[0])
    assert a.release_at(20.0, 1.0) == b.release_at(20.0, 1.0) != c.release_at(20.0, 1.0)
    assert a.release_at(20.0, 1.0) - 20.0 <= a.window
