"""Rock points in the tables (shoal.vehicle.rocks): what a scan shares, that the codec carries
them, that the frame ignores them, and that the plan keeps every slot off them - the least
move, the same plan from shuffled tables and from any observer's view - and is the paper's
plan when no rock is in sight."""

import sys
from pathlib import Path

import numpy as np
import pytest

from shoal import scenario
from shoal.clearing import clear_offset
from shoal.vehicle import acoustic as ac
from shoal.vehicle import rocks
from shoal.vehicle.planning import default_algorithms, hull_clearance, make_plan

sys.path.insert(0, str(Path(__file__).parent))
import fig7  # noqa: E402

ALGO = default_algorithms()
N = 6


def sc_():
    return scenario.from_dict({"name": "r", "seed": 0, "swarm": {
        "count": N, "positions": [[0.0, 0.0, 0.0]] * N},
                               "strategy": {"assignment": "tolc-uncross"}})


def tables_of(pos, rock_pts=(), seen_by=()):
    """Noise-free tables; the observers in ``seen_by`` also report the rock points."""
    out = {}
    for i, pi in pos.items():
        ent = [(j, *map(float, p - pi)) for j, p in pos.items() if j != i]
        if i in seen_by:
            ent += [(rocks.ROCK, *map(float, np.asarray(r) - pi)) for r in rock_pts]
        out[i] = [(j, ac.quantise(x), ac.quantise(y)) for j, x, y in ent]
    return out


def scene(seed):
    rng = np.random.default_rng(seed)
    return rng, {v: rng.uniform(-6, 6, 2) for v in range(1, N + 1)}


# ----------------------------------------------------------------- what a scan shares
def test_entries_one_point_per_cell_nearest_first_capped_and_order_free():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-6, 6, (400, 2))
    e = rocks.entries(pts)
    assert len(e) == rocks.MAX_ENTRIES and all(j == rocks.ROCK for j, _, _ in e)
    xy = np.array([(x, y) for _, x, y in e])
    d = np.hypot(*xy.T)
    assert np.all(np.diff(d) >= 0)  # nearest first
    cells = {tuple(c) for c in np.floor(xy / rocks.CELL_M).astype(int)}
    assert len(cells) == len(e)  # one per cell
    every = rocks.entries(pts, limit=10_000)
    cell_of = np.floor(pts / rocks.CELL_M).astype(int)
    for _, x, y in every:  # each is the nearest point of its cell
        mine = np.all(cell_of == np.floor(np.array([x, y]) / rocks.CELL_M).astype(int), axis=1)
        assert np.hypot(x, y) == pytest.approx(np.hypot(*pts[mine].T).min())
    assert rocks.entries(rng.permutation(pts)) == e
    assert rocks.entries(np.zeros((0, 2))) == [] and rocks.entries([[np.nan, 1.0]]) == []


def test_the_codec_carries_rock_entries():
    ent = [(2, 1.25, -3.5), (rocks.ROCK, 0.5, 0.75), (rocks.ROCK, -4.0, 2.0), (5, 6.0, 1.0)]
    frags = ac.encode_table((3, 1), 4, ent, 32)
    got = [ac.decode(f) for f in frags]
    back = sorted(e for f in got for e in f.entries)
    assert back == sorted(ent) and len(frags) > 1


# ----------------------------------------------------------------- the plan
def test_rock_entries_do_not_move_the_frame_and_no_rock_is_the_papers_plan():
    _, pos = scene(3)
    roster = sorted(pos)
    bare = make_plan(tables_of(pos), roster, (1, 1), 9, sc_(), ALGO)
    far = make_plan(tables_of(pos, [(60.0, 60.0)], seen_by=[2]), roster, (1, 1), 9, sc_(), ALGO)
    assert bare.rocks == () and bare.offset == (0.0, 0.0)
    assert all(np.allclose(far.positions[v], bare.positions[v]) for v in roster)
    assert far.slot == bare.slot
    assert far.rocks == ()  # too far from every slot to matter (rocks.relevant)


@pytest.mark.parametrize("seed", range(6))
def test_every_slot_keeps_clear_of_a_rock_by_the_least_move(seed):
    rng, pos = scene(seed)
    roster, sc = sorted(pos), sc_()
    free = make_plan(tables_of(pos), roster, (1, 1), 9, sc, ALGO)
    k = roster[int(rng.integers(N))]
    anchor = pos[min(roster)]  # the common frame is anchored at the lowest member
    rock = [anchor + np.asarray(free.slot[k]) + rng.uniform(-0.4, 0.4, 2)]
    seers = [int(v) for v in rng.choice(roster, 2, replace=False)]
    plan = make_plan(tables_of(pos, rock, seers), roster, (1, 1), 9, sc, ALGO)
    r = np.array(plan.rocks)
    # two seers, one point (rocks.relevant: one per cell), where the rock is
    assert len(r) == 1 and np.allclose(r, rock[0] - anchor, atol=rocks.CELL_M)
    s = np.array([plan.slot[v] for v in plan.members])
    gap = np.hypot(*(s[:, None, :] - r[None]).reshape(-1, 2).T).min()
    c = hull_clearance(sc)
    assert gap >= c - 1e-6
    # the least move: the free plan's slot set translated by clear_offset's answer (the
    # problem is invariant to a rigid motion, so it can be posed in the common frame)
    fs = np.array([free.slot[v] for v in free.members])
    want = clear_offset(fs, r, c)
    assert np.hypot(*plan.offset) == pytest.approx(np.hypot(*want), abs=1e-6)
    t = s.mean(axis=0) - fs.mean(axis=0)
    assert np.hypot(*t) == pytest.approx(np.hypot(*want), abs=1e-6)
    assert sorted(map(tuple, np.round(s - t, 6))) == sorted(map(tuple, np.round(fs, 6)))


@pytest.mark.parametrize("seed", range(4))
def test_the_plan_is_the_same_from_shuffled_tables(seed):
    rng, pos = scene(10 + seed)
    roster = sorted(pos)
    rock = [rng.uniform(-6, 6, 2) for _ in range(3)]
    tabs = tables_of(pos, rock, seen_by=roster[:3])
    a = make_plan(tabs, roster, (1, 1), 9, sc_(), ALGO)
    shuffled = {v: [tabs[v][i] for i in rng.permutation(len(tabs[v]))]
                for v in rng.permutation(roster)}
    b = make_plan({int(v): t for v, t in shuffled.items()}, roster, (1, 1), 10, sc_(), ALGO)
    assert a.ord_of == b.ord_of
    assert all(np.allclose(a.slot[v], b.slot[v], atol=1e-6) for v in roster)
    assert np.allclose(sorted(a.rocks), sorted(b.rocks), atol=1e-6)


# ----------------------------------------------------------------- a whole run
@pytest.mark.parametrize("seed", [24, 9])
def test_a_fig7_run_whose_slot_lay_on_a_rock_now_plans_clear_of_it(seed, tmp_path):
    """Fig. 7 seeds whose plan put a slot on a rock (0.02 m and 0.16 m from its surface)
    with the worst errors of the sweep (52 % / 138 %, 32 % / 70 %): with rocks in the tables
    every slot is at least a hull length from every rock and the errors are within the
    paper's bounds; with ``strategy.rocks = "none"`` the slot is back on the rock."""
    from shoal.obstacles import signed_clearance

    def gap(s):
        slots = np.array([v["slot"] for v in s["vehicles"]])
        return float(signed_clearance(slots, s["_scenario"].obstacles).min())

    # the per-link channel the seeds were picked on (the shared medium changes the run)
    s = fig7.summary(seed, tmp_path / "share", ["channel.collisions=none"])
    m = s["metrics"]
    assert s["converged"] and gap(s) > 1.0, gap(s)
    assert m["max_rel_distance_error"] < 0.25 and m["max_rel_angle_error"] < 0.40, m
    # (and no blocked-slot report, which would move the pattern off the rock too)
    paper = fig7.summary(seed, tmp_path / "none", ["strategy.rocks=none",
                                                   "strategy.blocked_slot=stay",
                                                   "channel.collisions=none"])
    assert gap(paper) < 0.5, gap(paper)


def test_rocks_inside_the_pattern_leave_the_papers_plan():
    """Rocks no move up to ``max_shift`` clears (a field of them under the whole pattern):
    the plan does not send the formation away, it is the plan without rocks."""
    _, pos = scene(5)
    roster, sc = sorted(pos), sc_()
    free = make_plan(tables_of(pos), roster, (1, 1), 9, sc, ALGO)
    fs = np.array([free.slot[v] for v in free.members]) + pos[min(roster)]
    lo, hi = fs.min(axis=0) - 1.0, fs.max(axis=0) + 1.0
    field = [(x, y) for x in np.arange(lo[0], hi[0], 1.0) for y in np.arange(lo[1], hi[1], 1.0)]
    assert np.hypot(*clear_offset(fs, np.array(field), hull_clearance(sc))) > \
        rocks.max_shift(sc.pattern.d_e)
    plan = make_plan(tables_of(pos, field, seen_by=roster), roster, (1, 1), 9, sc, ALGO)
    assert plan.rocks == () and plan.offset == (0.0, 0.0) and plan.slot == free.slot


@pytest.mark.parametrize("seed", range(8))
def test_leaving_out_far_rocks_and_far_disks_is_exact(seed):
    """rocks.relevant and clear_offset(max_norm=...) change no answer of interest: an
    answer up to the cap equals the answer over every point; a longer one stays longer."""
    rng = np.random.default_rng(seed)
    slots = rng.uniform(-5, 5, (10, 2))
    pts = np.vstack([rng.uniform(-12, 12, (30, 2)), slots[:2] + rng.uniform(-1, 1, (2, 2))])
    c, cap = 1.6, 2.0 + seed % 4
    full = clear_offset(slots, pts, c)
    kept = rocks.relevant(pts, slots, c, cap)
    assert len(kept) <= len(pts)
    cut = clear_offset(slots, kept, c, max_norm=cap)
    if np.hypot(*full) <= cap:
        assert np.allclose(cut, full, atol=1e-9)
    else:
        assert np.hypot(*cut) > cap
