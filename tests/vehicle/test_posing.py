"""The pattern's pose with the known rocks in mind (shoal.vehicle.posing, issue #14).

Scenes: six vehicles, rock points scattered over the pattern's area (at least 0.75 m apart,
so the per-cell reduction of shared points keeps all of them under any rotation).  The
checks are brute force: every slot against every rock point."""

import math

import numpy as np
import pytest

from shoal import scenario
from shoal.clearing import clear_offset
from shoal.tolc import to_pattern_frame
from shoal.vehicle import acoustic as ac
from shoal.vehicle import posing, rocks
from shoal.vehicle.planning import default_algorithms, hull_clearance, make_plan

ALGO = default_algorithms()
N = 6


def sc_(mode="share"):
    return scenario.from_dict({"name": "p", "seed": 0, "swarm": {
        "count": N, "positions": [[0.0, 0.0, 0.0]] * N}, "strategy": {"rocks": mode}})


def tables_of(pos, rock_pts, turn=0.0):
    """Noise-free compass-aligned tables, every vehicle reporting every rock point, the
    whole world turned by ``turn`` rad."""
    c, s = math.cos(turn), math.sin(turn)
    rot = np.array([[c, -s], [s, c]])
    out = {}
    for i, pi in pos.items():
        ent = [(j, *(rot @ (p - pi))) for j, p in pos.items() if j != i]
        ent += [(rocks.ROCK, *(rot @ (np.asarray(r) - pi))) for r in rock_pts]
        out[i] = [(j, ac.quantise(x), ac.quantise(y)) for j, x, y in ent]
    return out


def scene(seed):
    rng = np.random.default_rng(seed)
    pos = {v: rng.uniform(-5, 5, 2) for v in range(1, N + 1)}
    pts = []
    while len(pts) < 25:
        p = rng.uniform(-7, 7, 2)
        if all(np.hypot(*(p - q)) > 0.75 for q in pts) and \
                all(np.hypot(*(p - q)) > 1.0 for q in pos.values()):
            pts.append(p)
    return rng, pos, pts


def gap(plan, tabs):
    """Least distance of a slot to a rock point, every member's report in the common frame
    (the plan's own frame: no solve error in the check)."""
    pts = np.array([np.asarray(plan.positions[v]) + (x, y) for v in plan.members
                    for j, x, y in tabs[v] if j == rocks.ROCK])
    d = np.array(list(plan.slot.values()))[:, None] - pts[None]
    return float(np.hypot(d[..., 0], d[..., 1]).min())


def is_turned(seed):
    _, pos, pts = scene(seed)
    roster = sorted(pos)
    plan = make_plan(tables_of(pos, pts), roster, (1, 1), 9, sc_(), ALGO)
    free = make_plan(tables_of(pos, []), roster, (1, 1), 9, sc_(), ALGO)
    return not np.isclose(plan.axis_deg, free.axis_deg)


#: scenes whose eq. 5 pose no shift of at most 2 d_e clears (found by a search over seeds
#: 0-199 with is_turned; most dense scenes are cleared by the shift alone)
CASES = [7, 63, 69, 88]


@pytest.mark.parametrize("seed", CASES)
def test_these_scenes_need_a_turn(seed):
    assert is_turned(seed)


@pytest.mark.parametrize("k", range(2))
def test_a_turned_pose_keeps_every_slot_clear_brute_force(k):
    _, pos, pts = scene(CASES[k])
    tabs = tables_of(pos, pts)
    plan = make_plan(tabs, sorted(pos), (1, 1), 9, sc_(), ALGO)
    c = hull_clearance(sc_())
    kept = np.array(plan.rocks)  # one point per shared cell: exactly clear of those
    d = np.array(list(plan.slot.values()))[:, None] - kept[None]
    assert np.hypot(d[..., 0], d[..., 1]).min() >= c * (1 - 1e-9)
    # every member's report lies in the cell of a kept point (within its diagonal)
    assert gap(plan, tabs) >= c - rocks.CELL_M * math.sqrt(2)


@pytest.mark.parametrize("k", range(2))
def test_the_turn_has_the_shortest_longest_leg_of_every_clear_turn(k):
    """Oracle: every turn planned on its own, moved by clear_offset over all the points."""
    _, pos, pts = scene(CASES[k])
    roster = sorted(pos)
    sc = sc_()
    plan = make_plan(tables_of(pos, pts), roster, (1, 1), 9, sc, ALGO)
    ids = roster
    xy = np.array([pos[v] - pos[min(pos)] for v in ids])
    pat = ALGO.make_pattern("pyramid", sc.pattern.d_e, sc.pattern.phi_e_deg)
    rk = np.asarray(pts) - pos[min(pos)]
    best = math.inf
    for turn in posing.TURNS_DEG:
        p0 = ALGO.plan(ids, xy, pat, sc.strategy.assignment, turn_deg=turn)
        ax = math.radians(p0.axis_deg)
        s = to_pattern_frame(np.asarray(p0.slots), p0.origin, ax)
        h = to_pattern_frame(rk, p0.origin, ax)
        t = clear_offset(s - s.mean(axis=0), h - s.mean(axis=0), hull_clearance(sc))
        if np.hypot(*t) <= rocks.max_shift(sc.pattern.d_e):
            p = ALGO.plan(ids, xy, pat, sc.strategy.assignment, offset=tuple(t), turn_deg=turn)
            best = min(best, p.longest)
    longest = max(plan.legs[v][0] for v in roster)
    assert longest == pytest.approx(best, abs=0.02)  # quantised tables vs exact positions


@pytest.mark.parametrize("k", range(2))
def test_same_plan_from_shuffled_tables_and_a_turned_world(k):
    rng, pos, pts = scene(CASES[k])
    roster = sorted(pos)
    tabs = tables_of(pos, pts)
    a = make_plan(tabs, roster, (1, 1), 9, sc_(), ALGO)
    shuffled = {int(v): [tabs[v][i] for i in rng.permutation(len(tabs[v]))]
                for v in rng.permutation(roster)}
    b = make_plan(shuffled, roster, (1, 1), 10, sc_(), ALGO)
    assert a.ord_of == b.ord_of and a.axis_deg == pytest.approx(b.axis_deg, abs=1e-9)
    assert all(np.allclose(a.slot[v], b.slot[v], atol=1e-6) for v in roster)
    turn = 1.1
    c = make_plan(tables_of(pos, pts, turn), roster, (1, 1), 11, sc_(), ALGO)
    rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    assert c.ord_of == a.ord_of
    for v in roster:
        assert np.allclose(c.slot[v], rot @ np.asarray(a.slot[v]), atol=0.02)


def test_no_rock_within_reach_keeps_eq5_bit_for_bit_and_shift_keeps_the_old_rule():
    _, pos, _ = scene(3)
    roster = sorted(pos)
    free = make_plan(tables_of(pos, []), roster, (1, 1), 9, sc_(), ALGO)
    far = make_plan(tables_of(pos, [(40.0, 40.0), (-40.0, 3.0)]), roster, (1, 1), 9, sc_(),
                    ALGO)
    assert far.slot == free.slot and far.axis_deg == free.axis_deg and far.offset == (0, 0)
    for seed in CASES[:2]:
        _, pos, pts = scene(seed)
        old = make_plan(tables_of(pos, pts), sorted(pos), (1, 1), 9, sc_("shift"), ALGO)
        bare = make_plan(tables_of(pos, []), sorted(pos), (1, 1), 9, sc_("shift"), ALGO)
        assert old.axis_deg == bare.axis_deg  # "shift" never turns
