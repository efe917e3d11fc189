"""Whole swarms in memory: N real state machines, the fake world and the REAL channel model.

Safety property checked everywhere (:func:`assert_safe`): every plan made in one epoch, by
whichever vehicle, comes from the same digest and is the same plan (same ords, same slots).

These swarms run on the per-link channel (``channel.collisions = "none"``, what they were
written for: their time bounds assume each modem has the water to itself); the shared
medium's swarms are in test_swarm_medium.py.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from shoal import scenario, spawn
from shoal.vehicle import acoustic as ac

sys.path.insert(0, str(Path(__file__).parent))
from harness import Harness  # noqa: E402
from standins import algorithms  # noqa: E402

ALGO = algorithms()


def make(n: int, seed: int, **sections) -> tuple[scenario.Scenario, dict]:
    raw = {"name": "t", "seed": seed,
           "swarm": {"count": n, "spawn": {"area": [[-6.0, -6.0], [6.0, 6.0]],
                                           "min_separation": 2.0}}}
    for k, v in sections.items():
        raw[k] = v
    raw["channel"] = {"collisions": "none", **raw.get("channel", {})}
    sc = scenario.from_dict(raw)
    poses = {p.id: (p.x, p.y, p.heading_deg) for p in spawn.initial_poses(sc)}
    return sc, poses


def assert_safe(h: Harness) -> None:
    for epoch, plans in h.plans_by_epoch().items():
        first = plans[0][1]
        for vid, p in plans[1:]:
            assert p.digest == first.digest, f"epoch {epoch}: {vid} planned another set"
            assert dict(p.ord_of) == dict(first.ord_of)
            assert dict(p.slot) == dict(first.slot)


def planned_same_epoch(h: Harness) -> bool:
    vs = [h.vehicles[v] for v in h.live()]
    return all(v.plan is not None for v in vs) and len({v.plan.epoch for v in vs}) == 1


def formation_error(h: Harness) -> float:
    """Largest deviation of the final world positions from the plan's slots, after removing
    the common-frame translation (least squares over the members)."""
    veh = h.vehicles[h.live()[0]]
    plan = veh.plan
    ids = [v for v in h.live() if v in plan.ord_of]
    pos = np.array([(h.world.bodies[v].x, h.world.bodies[v].y) for v in ids])
    slots = np.array([plan.slot[v] for v in ids])
    off = (pos - slots).mean(axis=0)
    return float(np.max(np.hypot(*(pos - slots - off).T)))


@pytest.mark.parametrize("seed", range(10))
def test_sharing_agrees_under_loss_duplication_and_reordering(seed):
    sc, poses = make(8, seed, channel={"loss": 0.3, "duplicate_p": 0.2, "reorder_p": 0.3,
                                       "reorder_delay_s": 3.0})
    h = Harness(sc, poses, seed=seed, algo=ALGO)
    h.run(400, stop=planned_same_epoch)
    assert planned_same_epoch(h), h.phases()
    assert_safe(h)
    digests = {h.vehicles[v].plan.digest for v in h.ids}
    assert len(digests) == 1
    ords = sorted(h.vehicles[v].plan.ord_of[v] for v in h.ids)
    assert ords == list(range(8))
    acc = h.channel.accounting()
    assert acc["packets_dropped"].get("loss", 0) > 0 and acc["duplicates"] > 0
    for v in h.ids:
        c = h.vehicles[v].counters
        per_phase = sum(n for k, n in c.items() if k.startswith("tx_packets_"))
        assert per_phase == c["tx_packets"]
        assert sum(n for k, n in c.items() if k.startswith("tx_bytes_")) == c["tx_bytes"]
    assert sum(h.vehicles[v].counters["tx_packets"] for v in h.ids) == acc["transmissions"]


@pytest.mark.parametrize("controller,stop", [("hybrid", "formation"), ("consensus", "early"),
                                             ("consensus", "formation")])
def test_swarm_builds_the_pyramid(controller, stop):
    sc, poses = make(6, 3, strategy={"controller": controller, "consensus_stop": stop})
    h = Harness(sc, poses, seed=3, algo=ALGO)
    h.run(1500, stop=lambda h: h.all_in(("arrived",)))
    assert h.all_in(("arrived",)), h.phases()
    assert_safe(h)
    if controller == "hybrid":
        assert all(h.vehicles[v].outcome == "arrived" for v in h.ids)  # stopped by the rule
        assert formation_error(h) < 0.05  # exact world: TOLC legs land on the slots
        return
    # each vehicle stopped when its own visible neighbours agreed (|e_i| < eps_tr); with the
    # early stop that ends its mission, so the whole shape is only loosely bounded; with the
    # formation stop it holds and re-checks (its mission goes on: no outcome yet)
    eps = scenario.eps_tr(sc)
    assert all(h.vehicles[v].outcome == ("arrived" if stop == "early" else None)
               for v in h.ids)
    assert all(h.vehicles[v].ctx.last_error < eps for v in h.ids)
    assert all(h.vehicles[v].ctx.loops >= 1 for v in h.ids)
    assert {s.phase for v in h.ids for s in h.status[v]} >= {"consensus", "arrived"}
    assert formation_error(h) < sc.pattern.d_e


@pytest.mark.parametrize("seed,victim", [(1, 1), (2, 4), (3, 6)])
def test_lost_peer_triggers_rebuild_with_n_minus_1_distinct_slots(seed, victim):
    sc, poses = make(6, seed, strategy={"heartbeat_s": 4.0, "lost_after_s": 15.0},
                     channel={"loss": 0.2})
    h = Harness(sc, poses, seed=seed, algo=ALGO)
    h.run(400, stop=lambda h: h.vehicles[1].phase in ("transit", "arrived"))
    h.kill(victim)
    h.run(900, stop=lambda h: h.all_in(("arrived",)) and
          all(h.vehicles[v].epoch != (0, 0) for v in h.live()) and planned_same_epoch(h))
    live = h.live()
    assert h.all_in(("arrived",)) and planned_same_epoch(h), h.phases()
    assert_safe(h)
    plan = h.vehicles[live[0]].plan
    assert plan.epoch != (0, 0) and sorted(plan.members) == live
    assert sorted(plan.ord_of[v] for v in live) == list(range(5))
    assert formation_error(h) < 0.05
    st = h.status[live[0]][-1]
    assert victim in st.lost and victim not in st.members


def test_multi_hop_line_agrees_without_false_losses():
    """Acoustic range 6 m, vehicles 5 m apart on a line: each hears only its neighbours.
    Tables, agreement and liveness must all travel multi-hop; nobody may be declared lost.
    Per-link channel (``collisions = "none"``): on one shared medium a multi-hop line's
    liveness gossip is too slow for ``lost_after_s`` (docs/channel.md, "Not modelled")."""
    n = 7
    poses = {v: (5.0 * (v - 1), 0.5 * (v % 2), 0.0) for v in range(1, n + 1)}
    sc = scenario.from_dict({"name": "line", "seed": 2,
                             "channel": {"range_m": 6.0, "collisions": "none"},
                             "swarm": {"count": n, "positions": [list(p) for p in
                                                                 poses.values()]}})
    h = Harness(sc, poses, seed=2, algo=ALGO)
    h.run(900, stop=lambda h: h.all_in(("arrived",)))
    assert h.all_in(("arrived",)), h.phases()
    assert_safe(h)
    assert {h.vehicles[v].plan.epoch for v in h.ids} == {(0, 0)}  # no epoch change
    assert sum(h.vehicles[v].counters["repairs_sent"] for v in h.ids) > 0  # relayed
    assert h.channel.accounting()["packets_dropped"].get("range", 0) > 0
    assert formation_error(h) < 0.05


def test_late_vehicle_joins_instead_of_starting_a_conflicting_round():
    sc, poses = make(6, 4, strategy={"heartbeat_s": 4.0, "lost_after_s": 15.0})
    h = Harness(sc, poses, seed=4, algo=ALGO, start_at={3: 70.0})
    h.run(900, stop=lambda h: h.t > 75 and h.all_in(("arrived",)) and planned_same_epoch(h)
          and len(h.vehicles[1].plan.members) == 6)
    assert_safe(h)
    final = h.vehicles[1].plan
    assert len(final.members) == 6 and h.all_in(("arrived",)), h.phases()
    first = h.plans_by_epoch()
    assert any(len(ps[0][1].members) == 5 for ps in first.values())  # went on without it
    assert h.vehicles[3].counters["epochs"] >= 1
    assert formation_error(h) < 0.05


@pytest.mark.parametrize("seed", [5, 6])
def test_restarted_vehicle_never_makes_two_plans_for_one_epoch(seed):
    """A process restart loses the vehicle's state while its old table is out there: its new
    scan is a second version of its table.  No two vehicles may plan from different sets."""
    sc, poses = make(6, seed, strategy={"heartbeat_s": 4.0, "lost_after_s": 20.0},
                     channel={"loss": 0.2})
    h = Harness(sc, poses, seed=seed, algo=ALGO, img_sd=0.02)  # a rescan differs
    h.run(400, stop=lambda h: h.vehicles[2].phase == "share")
    h.run(h.t + 2.0)
    h.restart(2)
    h.run(1200, stop=lambda h: h.all_in(("arrived",)) and planned_same_epoch(h)
          and len(h.vehicles[1].plan.members) == 6)
    assert_safe(h)
    assert h.all_in(("arrived",)) and planned_same_epoch(h), h.phases()
    assert len(h.vehicles[1].plan.members) == 6
    assert sum(h.vehicles[v].counters["conflicts"] for v in h.ids) > 0  # the path was taken
    assert h.vehicles[1].plan.epoch != (0, 0)
    assert formation_error(h) < 0.2


def test_malformed_payloads_are_counted_not_raised():
    sc, poses = make(4, 7)
    h = Harness(sc, poses, seed=7, algo=ALGO)
    h.run(400, stop=planned_same_epoch)
    v = h.vehicles[2]
    digest, phase = v.plan.digest, v.phase
    rng = np.random.default_rng(0)
    good = ac.encode_heartbeat(ac.Heartbeat((0, 0), "share", False, 1, 4, (True,) * 4,
                                            (True,) * 4, (0,) * 4, 4))
    junk = [b"", b"\x00", bytes(rng.integers(0, 256, 40, dtype=np.uint8)), good[:-1] + bytes([good[-1] ^ 0xFF]),
            bytes([0x21]) + good[1:], good[:5] + ac._CRC.pack(0)]
    before = sum(n for k, n in v.counters.items() if k.startswith("rx_drop_"))
    for payload in junk * 5:
        h.inject(2, 1, payload)
    after = sum(n for k, n in v.counters.items() if k.startswith("rx_drop_"))
    assert after - before == len(junk) * 5
    assert v.plan.digest == digest and v.phase == phase
    h.inject(2, 99, good)  # unknown sender: dropped too
    assert v.counters["rx_drop_address"] == 1
