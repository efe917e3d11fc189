"""Hulls in the way of a moving vehicle: a dead hull (seen, no slot in the plan) on the
transit leg hampers it and is gone around; in the ADWCC loop it is an obstacle, not a
neighbour; a member's hull on the leg stops the leg too.  The fake world lets hulls pass
through each other, so without the watch the vehicle would drive right over them."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from shoal import pattern, scenario
from shoal.rng import stream
from shoal.vehicle.machine import Vehicle
from shoal.vehicle.motion import GIVE_WAY_TRIES, MotionContext, with_hulls
from shoal.vehicle.planning import EpochPlan
from shoal.vehicle.scan import ScanResult, frame_points

sys.path.insert(0, str(Path(__file__).parent))
import fig7  # noqa: E402
from harness import Harness, Statue  # noqa: E402
from standins import algorithms  # noqa: E402

ALGO = algorithms()
N, ME, DEAD = 7, 6, 7  # members 1..6, vehicle 7 dead (no slot)


def setup(start, dead_xy, seed=0, members=N - 1, **strategy):
    sc = scenario.from_dict({"name": "h", "seed": seed, "swarm": {
        "count": N, "positions": [[0.0, 0.0, 0.0]] * N}, "strategy": strategy,
        "camera": {"dropout": 0.1}})
    slots = pattern.make_pattern("pyramid", sc.pattern.d_e, sc.pattern.phi_e_deg) \
        .slots(members).xy
    slot = {v: tuple(map(float, slots[v - 1])) for v in range(1, members + 1)}
    poses = {v: (*slot[v], 90.0) for v in range(1, members + 1) if v != ME}
    poses[ME] = (float(start[0]), float(start[1]), 0.0)
    if dead_xy is not None:
        poses[DEAD] = (float(dead_xy[0]), float(dead_xy[1]), 45.0)
    pos = {v: poses[v][:2] for v in slot}
    d = np.subtract(slot[ME], pos[ME])
    legs = {v: (0.0, 0.0) for v in slot}
    legs[ME] = (float(np.hypot(*d)), float(np.degrees(np.arctan2(d[1], d[0])) % 360))
    plan = EpochPlan(epoch=(0, 0), digest=1, members=tuple(slot), unplaced=(),
                     positions=pos, ord_of={v: v - 1 for v in slot}, slot=slot,
                     parent={v: None for v in slot}, axis_deg=90.0, legs=legs)

    def factory(v):
        return Vehicle(v, sc, stream(seed, "vehicle", v), ALGO) if v == ME else Statue(v)
    h = Harness(sc, poses, seed=seed, vehicle_factory=factory)
    return sc, h, plan


def closest(h, who=DEAD) -> float:
    path = np.array(h.world.path[ME])
    b = h.world.bodies[who]
    return float(np.min(np.hypot(path[:, 0] - b.x, path[:, 1] - b.y)))


def dist_to_slot(h, plan) -> float:
    b = h.world.bodies[ME]
    return float(np.hypot(b.x - plan.slot[ME][0], b.y - plan.slot[ME][1]))


def contact(sc) -> float:
    """Centre distance at which two hulls (disks of half the diagonal) touch."""
    return math.hypot(sc.vehicle.length_m, sc.vehicle.width_m)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("hampered", ["detour", "adwcc"])
def test_a_dead_hull_on_the_leg_hampers_the_transit_and_is_gone_around(seed, hampered):
    start = np.array([3.5 + 1.0, -6.06 - 8.0])
    sc, h, plan = setup(start, None, seed=seed, hampered=hampered)
    mid = 0.5 * (start + np.asarray(plan.slot[ME]))
    sc, h, plan = setup(start, mid, seed=seed, hampered=hampered)
    h.adopt(ME, plan)
    h.run(2000, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    assert v.outcome == "arrived" and v.ctx.hampered and v.ctx.hull_stops >= 1, v.ctx.log
    assert closest(h) > contact(sc), v.ctx.log
    assert dist_to_slot(h, plan) < 2 * scenario.eps_tr(sc), v.ctx.log


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_adwcc_loops_treat_a_dead_hull_as_an_obstacle_not_a_neighbour(seed):
    """The loop starts 5 m off its slot with the dead hull on the straight way: it stops
    short of it, goes round and ends at its slot; the dead hull never enters the update as
    a neighbour (its vehicle holds no ord) but as an obstacle of eq. 6."""
    slot6 = np.asarray(setup((0, 0), None)[2].slot[ME])
    start = slot6 + np.array([-5.0, -0.5])
    dead = slot6 + np.array([-2.5, -0.25])
    sc, h, plan = setup(start, dead, seed=seed)
    h.adopt(ME, plan, loop="adwcc")
    h.run(2000, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    assert v.outcome == "arrived", v.ctx.log
    assert closest(h) > contact(sc), v.ctx.log
    assert dist_to_slot(h, plan) < 2 * scenario.eps_tr(sc), v.ctx.log
    assert all(f"sees [{DEAD - 1}" not in line for line in v.ctx.log)


def test_a_member_hull_on_the_leg_stops_the_transit_too():
    """A member (vehicle 1 here, sitting where vehicle 6's leg runs) is not an obstacle of
    the loop, but the transit watch does not run into any hull."""
    sc, h, plan = setup((0, 0), None, settle="none")
    slot6 = np.asarray(plan.slot[ME])
    start = slot6 + np.array([0.0, -8.0])
    sc, h, plan = setup(start, None, settle="none")
    h.world.bodies[1].x, h.world.bodies[1].y = float(slot6[0]), float(slot6[1] - 4.0)
    h.adopt(ME, plan)
    h.run(2000, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    assert v.ctx.hull_stops >= 1 and closest(h, 1) > contact(sc), v.ctx.log
    # it gave way GIVE_WAY_TRIES times, then went round as for any obstacle
    assert sum("gave way" in line for line in v.ctx.log) == GIVE_WAY_TRIES, v.ctx.log
    assert v.ctx.hampered and v.ctx.detours >= 1, v.ctx.log


def test_a_member_that_moves_on_is_given_way_and_the_leg_resumed():
    sc, h, plan = setup((0, 0), None, settle="none")
    slot6 = np.asarray(plan.slot[ME])
    start = slot6 + np.array([0.0, -8.0])
    sc, h, plan = setup(start, None, settle="none")
    b1 = h.world.bodies[1]
    b1.x, b1.y = float(slot6[0]), float(slot6[1] - 4.0)
    v = h.vehicles[ME]

    def leave(h):  # once vehicle 6 has stopped for it, vehicle 1 moves off to its slot
        if v.ctx is not None and v.ctx.member_stops and h.world.path[ME]:
            b1.x, b1.y = plan.slot[1]
        return v.phase == "arrived"
    h.adopt(ME, plan)
    h.run(2000, stop=leave)
    assert v.outcome == "arrived" and not v.ctx.hampered and v.ctx.detours == 0, v.ctx.log
    assert sum("gave way" in line for line in v.ctx.log) == 1, v.ctx.log
    assert closest(h, 1) > contact(sc)
    assert dist_to_slot(h, plan) < 1e-6  # exact world: the resumed leg ends on the slot


def test_with_hulls_adds_only_the_hulls_without_a_slot():
    sc, h, plan = setup((0, 0), (1, 1))
    ctx = MotionContext(me=ME, plan=plan, sc=sc, algo=ALGO, compass=lambda: 0.0,
                        position=lambda: np.zeros(2), set_phase=lambda p: None)
    rock = np.array([[5.0, 5.0]])
    s = ScanResult({1: (2.0, 0.0), DEAD: (0.0, 3.0)}, {1: 1, DEAD: 1}, rock)
    pts = with_hulls(ctx, s)
    assert pts[0].tolist() == [5.0, 5.0] and len(pts) == 1 + 8
    ring = pts[1:] - np.array([0.0, 3.0])
    np.testing.assert_allclose(np.hypot(*ring.T), ctx.hull_radius)
    # every member seen, no dead one: the scan's own points, unchanged
    s = ScanResult({1: (2.0, 0.0)}, {1: 1}, rock)
    assert with_hulls(ctx, s) is rock
    from shoal import wire
    f = wire.CameraFrame(seq=1, t_taken=0.0, heading_deg=0.0, ok=True, neighbours=(
        wire.Detection(id=1, x=2.0, y=0.0), wire.Detection(id=ME, x=9.0, y=9.0)),
        obstacles=((5.0, 5.0),))
    fp = frame_points(f, ME, 0.3)
    assert len(fp) == 1 + 8 and np.allclose(np.hypot(*(fp[1:] - [2.0, 0.0]).T), 0.3)


def test_a_member_parked_at_its_slot_is_gone_round_at_once():
    """Vehicle 1 sits on its own slot, right on vehicle 6's leg: it will not move, so there
    is no giving way (it cost the reef runs minutes), only the detour."""
    _, _, plan = setup((0, 0), None)
    s1, s6 = np.asarray(plan.slot[1]), np.asarray(plan.slot[ME])
    start = s1 + 4.0 * (s1 - s6) / np.hypot(*(s1 - s6))
    sc, h, plan = setup(start, None)
    h.adopt(ME, plan)
    h.run(2000, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    assert v.ctx.hull_stops >= 1 and v.ctx.member_stops == 0, v.ctx.log
    assert not any("gave way" in line for line in v.ctx.log), v.ctx.log
    assert v.ctx.detours >= 1 and v.outcome == "arrived", v.ctx.log
    assert closest(h, 1) > contact(sc)
    assert dist_to_slot(h, plan) < 2 * scenario.eps_tr(sc), v.ctx.log


@pytest.mark.parametrize("seed", [37, 87])
def test_no_vehicle_ends_far_from_a_slot_by_a_rock(seed, tmp_path):
    """Fig. 7 seeds whose slot lies by a rock with parked hulls round it: the vehicle used
    to detour away from it (the rock by the slot kept "the way to the goal" blocked) and
    then stop 5.7-5.8 m off as "slot blocked" because a parked member cut its moves.  Now
    it ends by the rock (the measured tail of docs/results.md)."""
    s = fig7.summary(seed, tmp_path)
    off = {v["id"]: v["slot_error_m"] for v in s["vehicles"]}
    assert max(off.values()) < 1.5, off
