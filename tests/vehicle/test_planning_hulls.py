"""Planning keeps slots clear of hulls that hold no slot (a killed vehicle's): every slot
``hull_clearance`` away, the least move (oracle), the same plan from shuffled tables, the plan
moving with a rigid motion of the scene, and no move at all without such a hull."""

import math

import numpy as np
import pytest

from shoal import scenario
from shoal.vehicle.planning import default_algorithms, hull_clearance, make_plan

ALGO = default_algorithms()
N = 6


def sc_(assignment="tolc-uncross"):
    return scenario.from_dict({"name": "p", "seed": 0, "swarm": {
        "count": N, "positions": [[0.0, 0.0, 0.0]] * N},
                               "strategy": {"assignment": assignment}})


def tables_of(pos: dict[int, np.ndarray], observers, rng=None, noise=0.0):
    """Each observer's table: every other hull's position relative to it."""
    out = {}
    for i in observers:
        ent = []
        for j, p in pos.items():
            if j != i:
                d = p - pos[i] + (rng.uniform(-noise, noise, 2) if noise else 0.0)
                ent.append((j, float(d[0]), float(d[1])))
        out[i] = ent
    return out


def scene(seed):
    rng = np.random.default_rng(seed)
    pos = {v: rng.uniform(-6, 6, 2) for v in range(1, N + 1)}
    return rng, pos


def slot_gap(plan, dead_xy):
    s = np.array([plan.slot[v] for v in plan.members])
    return float(np.min(np.hypot(*(s - np.asarray(dead_xy)).T)))


def plan_with_dead_on_a_slot(seed, dead=3, assignment="tolc-uncross"):
    """Members' positions from ``seed``; the dead hull put right by one of the slots the
    plan without it would make (the case measured in the kill runs)."""
    sc = sc_(assignment)
    rng, pos = scene(seed)
    roster = [v for v in pos if v != dead]
    live = {v: pos[v] for v in roster}
    free = make_plan(tables_of(live, roster), roster, (1, 1), 7, sc, ALGO)
    k = roster[int(rng.integers(len(roster)))]
    anchor = pos[min(roster)]  # the common frame is anchored at the lowest member
    pos[dead] = anchor + np.asarray(free.slot[k]) + rng.uniform(-0.3, 0.3, 2)
    return sc, rng, pos, roster, free


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("assignment", ["tolc-uncross", "tolc", "hungarian"])
def test_every_slot_keeps_the_clearance_from_a_dead_hull(seed, assignment):
    sc, _, pos, roster, free = plan_with_dead_on_a_slot(seed, assignment=assignment)
    p = make_plan(tables_of(pos, roster), roster, (1, 1), 7, sc, ALGO)
    assert p.members == tuple(roster) and 3 in p.hulls and 3 not in p.slot
    dead = np.asarray(p.hulls[3])
    assert slot_gap(p, dead) >= hull_clearance(sc) - 1e-6
    assert slot_gap(free, dead) < hull_clearance(sc)  # it was in the way before
    # the pattern only moved: same shape, same axis, the slot set translated by one vector
    assert p.axis_deg == pytest.approx(free.axis_deg)
    assert sorted(p.ord_of.values()) == list(range(len(roster)))
    moved = np.hypot(*p.offset)
    assert 0 < moved <= hull_clearance(sc) + 1e-9  # one hull: never more than the clearance
    slots_p = np.array(sorted(p.slot.values()))
    slots_f = np.array(sorted(free.slot.values()))
    # same set of slots up to one translation of length |offset|
    d = slots_p.mean(axis=0) - slots_f.mean(axis=0)
    assert np.hypot(*d) == pytest.approx(moved, abs=1e-9)
    np.testing.assert_allclose(np.sort(slots_p - d, axis=0), np.sort(slots_f, axis=0),
                               atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_the_same_plan_from_shuffled_tables(seed):
    """Every member plans from the same set held in its own order: the tables and the
    roster in any order give the identical plan (bit for bit); the entries of a table in
    any order (each origin sends its own sorted, so members never differ there) the same
    assignment and offset up to the rounding of the frame's sums."""
    sc, rng, pos, roster, _ = plan_with_dead_on_a_slot(seed)
    tabs = tables_of(pos, roster, rng, noise=0.2)
    p = make_plan(tabs, roster, (1, 1), 7, sc, ALGO)
    for _ in range(4):
        shuffled = {int(v): tabs[v] for v in rng.permutation(roster)}
        q = make_plan(shuffled, [int(v) for v in rng.permutation(roster)], (1, 1), 7, sc, ALGO)
        assert q.slot == p.slot and q.ord_of == p.ord_of and q.legs == p.legs
        assert q.offset == p.offset and q.hulls == p.hulls
        mixed = {v: [e[k] for k in rng.permutation(len(e))] for v, e in shuffled.items()}
        q = make_plan(mixed, roster, (1, 1), 7, sc, ALGO)
        assert q.ord_of == p.ord_of and q.hulls.keys() == p.hulls.keys()
        np.testing.assert_allclose(q.offset, p.offset, atol=1e-9)
        for v in roster:
            np.testing.assert_allclose(q.slot[v], p.slot[v], atol=1e-9)


def rotate(tables, angle):
    c, s = math.cos(angle), math.sin(angle)
    return {v: [(j, c * x - s * y, s * x + c * y) for j, x, y in ent]
            for v, ent in tables.items()}


@pytest.mark.parametrize("seed", range(5))
def test_a_rigid_motion_of_the_scene_moves_the_plan_with_it(seed):
    """Compasses turned by the same angle rotate every table; a translation of the scene
    does not change them at all.  The plan turns with the scene: the same slots per vehicle
    (rotated), the same offset in the pattern frame."""
    sc, rng, pos, roster, _ = plan_with_dead_on_a_slot(seed)
    tabs = tables_of(pos, roster)
    p = make_plan(tabs, roster, (1, 1), 7, sc, ALGO)
    a = float(rng.uniform(0, 2 * np.pi))
    q = make_plan(rotate(tabs, a), roster, (1, 1), 7, sc, ALGO)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    assert q.ord_of == p.ord_of
    for v in roster:
        np.testing.assert_allclose(q.slot[v], rot @ np.asarray(p.slot[v]), atol=1e-6)
    np.testing.assert_allclose(q.offset, p.offset, atol=1e-6)
    assert (q.axis_deg - p.axis_deg - math.degrees(a) + 180) % 360 == pytest.approx(180)


@pytest.mark.parametrize("seed", range(5))
def test_no_dead_hull_or_one_far_away_leaves_the_paper_plan(seed):
    sc = sc_()
    _, pos = scene(seed)
    roster = list(pos)
    p = make_plan(tables_of(pos, roster), roster, (1, 1), 7, sc, ALGO)
    assert p.hulls == {} and p.offset == (0.0, 0.0)
    pts = np.array([np.asarray(p.positions[v]) for v in roster])
    pat = ALGO.make_pattern(sc.pattern.kind, sc.pattern.d_e, sc.pattern.phi_e_deg)
    ref = ALGO.plan(roster, pts, pat, sc.strategy.assignment)
    for v in roster:
        assert p.slot[v] == tuple(float(c) for c in ref.slot_of(v))
    # a dead hull far from every slot: seen and carried, but the plan does not move
    members = roster[:-1]
    live = make_plan(tables_of({v: pos[v] for v in members}, members), members, (1, 1), 7,
                     sc, ALGO)
    far = dict(pos)
    far[roster[-1]] = np.array([60.0, 60.0])
    q = make_plan(tables_of(far, members), members, (1, 1), 7, sc, ALGO)
    assert roster[-1] in q.hulls and q.offset == (0.0, 0.0)
    for v in members:
        np.testing.assert_allclose(q.slot[v], live.slot[v], atol=1e-9)
        assert q.ord_of[v] == live.ord_of[v]
