"""No deadlocks between vehicles (issue #14 item 3): legs that meet get the plan's order,
waits and side steps (shoal.vehicle.rightofway), and a slot nobody can reach is reported
and re-planned (shoal.vehicle.blocked).

The fake world lets hulls pass through each other, so a contact is measured, not
prevented by the world: two hull disks (half the diagonal each) overlapping while they
close or part faster than 0.3 m/s (the issue's bound)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from shoal import scenario
from shoal.vehicle import rightofway as row
from shoal.vehicle.planning import EpochPlan, hull_clearance

sys.path.insert(0, str(Path(__file__).parent))
from harness import Harness  # noqa: E402
from standins import algorithms  # noqa: E402
from test_swarm import ALGO, assert_safe, make  # noqa: E402

CONTACT_MPS = 0.3
L = 8.0
SQUARE = [(-L / 2, -L / 2), (L / 2, -L / 2), (L / 2, L / 2), (-L / 2, L / 2)]
HEAD_ON = ([(0.0, 0.0), (L, 0.0)], [(L, 0.0), (0.0, 0.0)])
SWAP = (SQUARE, [SQUARE[2], SQUARE[3], SQUARE[0], SQUARE[1]])  # each to the diagonal


def plan_of(starts, slots, ords=None, shift=(0.0, 0.0)) -> EpochPlan:
    ids = tuple(range(1, len(starts) + 1))
    st = {v: (starts[v - 1][0] + shift[0], starts[v - 1][1] + shift[1]) for v in ids}
    sl = {v: (slots[v - 1][0] + shift[0], slots[v - 1][1] + shift[1]) for v in ids}
    legs = {}
    for v in ids:
        d = np.subtract(sl[v], st[v])
        legs[v] = (float(np.hypot(*d)), float(np.degrees(np.arctan2(d[1], d[0])) % 360))
    return EpochPlan(epoch=(0, 0), digest=1, members=ids, unplaced=(), positions=st,
                     ord_of=dict(ords or {v: v - 1 for v in ids}), slot=sl,
                     parent={v: None if v == 1 else 1 for v in ids}, axis_deg=90.0, legs=legs)


def scen(n, seed=0, **strategy):
    return scenario.from_dict({"name": "h", "seed": seed, "strategy": strategy,
                               "swarm": {"count": n, "positions": [[0.0, 0.0, 0.0]] * n},
                               "camera": {"dropout": 0.1}})


def fly(case, seed, **strategy):
    """Every member adopts the plan at once; (harness, contacts above 0.3 m/s)."""
    starts, slots = case
    sc = scen(len(starts), seed, **strategy)
    plan = plan_of(starts, slots)
    poses = {v: (*plan.positions[v], plan.legs[v][1]) for v in plan.members}
    h = Harness(sc, poses, seed=seed, algo=algorithms(), move_frac=0.05)
    for v in plan.members:
        h.adopt(v, plan)
    touch = math.hypot(sc.vehicle.length_m, sc.vehicle.width_m)
    prev, contacts = h.positions(), 0
    while h.t < 600 and not h.all_in(("arrived",)):
        h.step()
        cur = h.positions()
        for a in cur:
            for b in cur:
                if a < b and math.dist(cur[a], cur[b]) < touch:
                    rel = np.subtract(cur[a], prev[a]) - np.subtract(cur[b], prev[b])
                    contacts += float(np.hypot(*rel)) / h.dt > CONTACT_MPS
        prev = cur
    return h, plan, contacts


def shape_error(h, plan) -> float:
    """Worst |(p_j - p_i) - (s_j - s_i)| / |s_j - s_i| over pairs (the formation is relative)."""
    ids = list(plan.members)
    worst = 0.0
    for i in ids:
        for j in ids:
            if i < j:
                want = np.subtract(plan.slot[j], plan.slot[i])
                got = np.subtract(h.positions()[j], h.positions()[i])
                worst = max(worst, float(np.hypot(*(got - want)) / np.hypot(*want)))
    return worst


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("case", [HEAD_ON, SWAP], ids=["head-on", "swap-4"])
def test_legs_that_meet_finish_without_contact_and_converge(case, seed):
    h, plan, contacts = fly(case, seed)
    vs = [h.vehicles[v] for v in plan.members]
    assert h.all_in(("arrived",)) and all(v.outcome == "arrived" for v in vs), h.phases()
    assert contacts == 0
    assert all(v.ctx.loops < 20 and not v.ctx.gave_up for v in vs)
    assert shape_error(h, plan) < 0.25  # the paper's distance bound, every pair


def test_the_swap_without_the_schedule_touches():
    """The property above is not free: the reactive give-way alone lets the four meet in
    the middle (hulls coming from the side are out of the camera's 60 deg)."""
    _, _, contacts = fly(SWAP, 0, crossing="give_way")
    assert contacts > 0


def test_schedule_ends_and_follows_the_order():
    """Waits are bounded numbers; the first in the order never waits; nobody's wait is
    needed for a member after it: legs far apart in space get no wait at all."""
    sc = scen(4)
    sch = row.schedule(plan_of(*SWAP), sc, 0.9)
    assert sorted(t.rank for t in sch.values()) == [0, 1, 2, 3]
    first = next(t for t in sch.values() if t.rank == 0)
    assert first.wait_s == 0.0 and first.via is None
    bound = row.MAX_DELAY_S + max(row.SIDESTEP) * 10 / (row.SLOW * sc.vehicle.max_speed) + 20
    assert all(0.0 <= t.wait_s <= bound and not t.unresolved for t in sch.values())
    assert any(t.wait_s > 0 for t in sch.values())
    apart = plan_of([(0, 0), (0, 30), (30, 0), (30, 30)], [(0, 5), (0, 35), (30, 5), (30, 35)])
    assert all(t.wait_s == 0.0 and t.via is None for t in row.schedule(apart, sc, 0.9).values())


@pytest.mark.parametrize("case", [HEAD_ON, SWAP], ids=["head-on", "swap-4"])
def test_schedule_is_the_same_from_any_order_and_moves_with_the_plan(case):
    sc = scen(len(case[0]))
    a = row.schedule(plan_of(*case), sc, 0.9)
    rev = plan_of(*case)
    rev = EpochPlan(**{**rev.__dict__, "positions": dict(reversed(rev.positions.items())),
                       "slot": dict(reversed(rev.slot.items()))})
    assert row.schedule(rev, sc, 0.9) == a
    b = row.schedule(plan_of(*case, shift=(13.25, -7.5)), sc, 0.9)
    for v, t in a.items():
        assert (b[v].rank, b[v].wait_s) == (t.rank, t.wait_s)
        if t.via is not None:
            assert b[v].via == pytest.approx((t.via[0] + 13.25, t.via[1] - 7.5), abs=1e-9)


def blocked_run(mode, seed):
    """A 6-vehicle swarm plans; then a rock nobody saw appears on the last member's slot."""
    sc, poses = make(6, seed, strategy={"blocked_slot": mode})
    h = Harness(sc, poses, seed=seed, algo=ALGO)
    h.run(400, stop=lambda h: all(h.vehicles[v].plan is not None for v in h.ids))
    plan = h.vehicles[1].plan
    off = np.mean([np.subtract(poses[v][:2], plan.positions[v]) for v in plan.members], axis=0)
    rock = (*np.add(plan.slot[plan.members[-1]], off), 0.6)
    h.world.circles = np.array([rock])
    h.run(1500, stop=lambda h: h.all_in(("arrived",)))
    assert_safe(h)
    return sc, h, plan, rock


@pytest.mark.parametrize("seed", [3, 4])
def test_an_unreachable_slot_is_reported_and_the_swarm_replans(seed):
    sc, h, first, rock = blocked_run("replan", seed)
    vs = [h.vehicles[v] for v in h.ids]
    assert h.all_in(("arrived",)), h.phases()
    assert len({p.epoch for _, p in h.plans}) == 2  # one re-plan, not a loop of them
    assert sum(v.counters["slot_reports"] for v in vs) == 1
    assert all(not v.ctx.gave_up and v.ctx.loops < 10 for v in vs)
    last = vs[0].plan
    assert last.epoch != first.epoch and not any(v.ctx.slot_blocked for v in vs)
    # the new slots, where the vehicles ended (the plan's frame moved to the world), keep
    # a hull off the rock
    ids = list(last.members)
    pos = np.array([h.positions()[v] for v in ids])
    slots = np.array([last.slot[v] for v in ids])
    world = slots + (pos - slots).mean(axis=0)
    gap = np.hypot(world[:, 0] - rock[0], world[:, 1] - rock[1]) - rock[2]
    assert gap.min() > 0.5 * math.hypot(sc.vehicle.length_m, sc.vehicle.width_m)
    assert hull_clearance(sc) > 0 and float(np.max(np.hypot(*(pos - world).T))) < 0.3


def test_with_stay_the_blocked_slot_stays_a_hole():
    _, h, first, _ = blocked_run("stay", 3)
    assert len({p.epoch for _, p in h.plans}) == 1
    assert any(h.vehicles[v].ctx.slot_blocked for v in h.ids)


def meet(s, a, b, sat) -> bool:
    """One start delay (``a.wait``) at a time: the schedule's test before _Sched.blocked."""
    t_end = max(a.done_by(s.v, s.turn), b.done_by(s.v, s.turn)) + row.STEP_S
    t = np.arange(0.0, t_end, row.STEP_S)
    a0, a1 = (np.searchsorted(a.s, x, side=sd)
              for x, sd in zip(a.window(t, s.v, s.turn), ("left", "right"), strict=True))
    b0, b1 = (np.searchsorted(b.s, x, side=sd)
              for x, sd in zip(b.window(t, s.v, s.turn), ("left", "right"), strict=True))
    a1, b1 = np.maximum(a1, a0 + 1), np.maximum(b1, b0 + 1)
    return bool(np.any(sat[a1, b1] - sat[a0, b1] - sat[a1, b0] + sat[a0, b0] > 0))


@pytest.mark.parametrize("seed", range(4))
def test_the_delays_tested_at_once_answer_as_each_delay_alone(seed):
    """_Sched.blocked (every start delay against one leg in one array) is an optimisation
    of the one-delay test (meet, above): on random legs, side steps, corners and delays
    they agree for every delay - the schedule, and so every run, is the same."""
    rng = np.random.default_rng(seed)
    s = row._Sched(scen(2, seed), {})
    for _ in range(12):
        way_a = [tuple(rng.uniform(-6, 6, 2)) for _ in range(rng.integers(2, 4))]
        way_b = [tuple(rng.uniform(-6, 6, 2)) for _ in range(rng.integers(2, 4))]
        # a hold is the arc length of a side-step point: the end of the first segment
        hold = float(rng.choice([0.0, math.dist(way_a[0], way_a[1])]))
        a = s.leg(way_a, hold, 0.0)
        b = s.leg(way_b, float(rng.choice([0.0, math.dist(way_b[0], way_b[1])])),
                  float(rng.integers(0, 30)))
        sat = s.close(a, b)
        waits = np.asarray(row.DELAYS[: int(rng.integers(1, len(row.DELAYS)))], dtype=float)
        one = [meet(s, row._Leg(a.pts, a.s, hold, float(w), a.corners), b, sat) for w in waits]
        assert s.blocked(a, waits, b, sat).tolist() == one
    # and the case mix is not degenerate: a crossing pair meets at delay 0, not at 90 s
    a = s.leg([(-4.0, 0.0), (4.0, 0.0)])
    b = s.leg([(0.0, -4.0), (0.0, 4.0)])
    got = s.blocked(a, np.array([0.0, 90.0]), b, s.close(a, b)).tolist()
    assert got == [True, False]
