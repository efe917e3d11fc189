"""Assignment methods: permutations, invariances, exact optima, crossings (properties)."""

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shoal.geometry as geometry
from shoal.assign import METHODS, longest_leg_floor, plan
from shoal.geometry import count_crossings
from shoal.pattern import make_pattern
from shoal.tolc import pattern_pose
from shoal.uncross import uncross

PATTERN = make_pattern("pyramid", 3.5, 30.0)
FAST = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ---------------------------------------------------------------- exact crossing oracle
def _to_int(*arrays):
    """All coordinates as Python ints on one common (power-of-two) denominator: exact."""
    fr = [[Fraction(float(v)) for v in np.asarray(a, dtype=float).ravel()] for a in arrays]
    den = max((f.denominator for a in fr for f in a), default=1)
    return [np.array([f.numerator * (den // f.denominator) for f in a], dtype=object)
            .reshape(-1, 2) for a in fr]


def _sgn(v):
    return (v > 0) - (v < 0)


def _orient(p, q, r):
    return _sgn((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))


def _exact_cross(a0, a1, b0, b1):
    """The crossing definition of shoal.geometry, in exact integer arithmetic."""
    a0, a1, b0, b1 = (tuple(v) for v in (a0, a1, b0, b1))
    if a0 == b0 or a1 == b1:
        return False
    o1, o2, o3, o4 = _orient(a0, a1, b0), _orient(a0, a1, b1), _orient(b0, b1, a0), _orient(b0, b1, a1)
    on_a = a0 != a1 and o1 == 0 and o2 == 0
    on_b = not on_a and b0 != b1 and o3 == 0 and o4 == 0
    if on_a or on_b:
        base, u = (a0, (a1[0] - a0[0], a1[1] - a0[1])) if on_a else (b0, (b1[0] - b0[0], b1[1] - b0[1]))

        def t(p):
            return (p[0] - base[0]) * u[0] + (p[1] - base[1]) * u[1]

        ta0, ta1, tb0, tb1 = t(a0), t(a1), t(b0), t(b1)
        meet = max(min(ta0, ta1), min(tb0, tb1)) <= min(max(ta0, ta1), max(tb0, tb1))
        old = (abs(ta1 - ta0), abs(tb1 - tb0))
        new = (abs(tb1 - ta0), abs(ta1 - tb0))
        better = sum(new) < sum(old) or (sum(new) == sum(old) and max(new) < max(old))
        return meet and better
    if a0 == a1 and b0 == b1:
        return False
    return o1 * o2 <= 0 and o3 * o4 <= 0


def oracle_count(starts, goals):
    """Independent O(n^2) exact count (bounding-box prefilter: float comparisons are exact)."""
    s, g = np.asarray(starts, float), np.asarray(goals, float)
    lo, hi = np.minimum(s, g), np.maximum(s, g)
    i, j = np.triu_indices(len(s), k=1)
    near = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    si, gi = _to_int(s, g)
    return sum(_exact_cross(si[a], gi[a], si[b], gi[b]) for a, b in zip(i[near], j[near], strict=True))


# ---------------------------------------------------------------- helpers
def random_points(seed, n, kind="square"):
    rng = np.random.default_rng(seed)
    if kind == "square":
        return rng.uniform(-10, 10, (n, 2))
    if kind == "strip":
        return rng.uniform(-1, 1, (n, 2)) * [20, 2] + rng.uniform(-50, 50, 2)
    if kind == "clusters":
        centres = rng.uniform(-30, 30, (3, 2))
        return centres[rng.integers(0, 3, n)] + rng.normal(0, 2, (n, 2))
    raise ValueError(kind)


def rigid(points, angle, shift):
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]]) + shift


def ords(p, ids):
    return [p.ord_of[v] for v in ids]


SEEDS = st.integers(0, 2**32 - 1)
KINDS = st.sampled_from(["square", "strip", "clusters"])


# ---------------------------------------------------------------- permutation + invariances
@pytest.mark.parametrize("method", METHODS)
@settings(FAST, max_examples=60)
@given(seed=SEEDS, n=st.integers(1, 30), kind=KINDS, angle=st.floats(-math.pi, math.pi),
       shift=st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), data=st.data())
def test_permutation_and_invariance_to_listing_order_and_rigid_motion(
        method, seed, n, kind, angle, shift, data):
    pts = random_points(seed, n, kind)
    rng = np.random.default_rng(seed + 1)
    ids = [int(v) for v in rng.choice(10 * n + 5, n, replace=False) + 1]
    base = plan(ids, pts, PATTERN, method)
    assert sorted(base.ord_of.values()) == list(range(n))
    assert sorted(base.id_of_ord) == sorted(ids)
    # listing order
    shuffle = data.draw(st.permutations(range(n)))
    shuffled = plan([ids[k] for k in shuffle], pts[list(shuffle)], PATTERN, method)
    assert shuffled.ord_of == base.ord_of
    assert np.allclose(shuffled.slots, base.slots)
    # translation + rotation of all points: same vehicle -> same slot, slots move along
    moved = plan(ids, rigid(pts, angle, np.array(shift)), PATTERN, method)
    assert ords(moved, ids) == ords(base, ids)
    assert np.allclose(moved.slots, rigid(base.slots, angle, np.array(shift)), atol=1e-6)
    assert moved.crossings == base.crossings
    assert math.isclose(moved.total, base.total, rel_tol=1e-9, abs_tol=1e-9)


DEGENERATE = {
    "one": [[2.0, 3.0]],
    "two": [[0.0, 0.0], [4.0, 0.0]],
    "coincident": [[1.0, 1.0]] * 4,
    "square": [[0, 0], [1, 0], [1, 1], [0, 1]],
    "hexagon": [[math.cos(k * math.pi / 3), math.sin(k * math.pi / 3)] for k in range(6)],
    "hexagon+centre": [[0.0, 0.0]] + [[math.cos(k * math.pi / 3), math.sin(k * math.pi / 3)]
                                      for k in range(6)],
    "line symmetric": [[x, 0.0] for x in (-3, -1, 1, 3)],
    "line skewed": [[x, 0.0] for x in (0, 1, 2, 7)],
    "grid 3x3": [[x, y] for x in range(3) for y in range(3)],
    "grid 4x5": [[x, y] for x in range(4) for y in range(5)],
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", sorted(DEGENERATE))
def test_degenerate_sets_are_invariant_to_rotation_and_listing_order(method, name):
    pts = np.array(DEGENERATE[name], dtype=float) * 3.0
    n = len(pts)
    ids = list(range(3, 3 + 2 * n, 2))
    base = plan(ids, pts, PATTERN, method)
    assert sorted(base.ord_of.values()) == list(range(n))
    for k, angle in enumerate((0.3, math.pi / 2, 2.0, -1.1, math.pi)):
        if name == "coincident":      # rotation is unobservable: only translation matters
            angle = 0.0
        shift = np.array([17.0 * k, -5.0])
        moved = plan(ids[::-1], rigid(pts, angle, shift)[::-1], PATTERN, method)
        assert ords(moved, ids) == ords(base, ids), (name, angle)
        assert np.allclose(moved.slots, rigid(base.slots, angle, shift), atol=1e-6)


def test_single_vehicle_takes_the_slot_where_it_is():
    p = plan([7], np.array([[2.5, -1.0]]), PATTERN, "tolc")
    assert p.ord_of == {7: 0} and np.allclose(p.slot_of(7), [2.5, -1.0])
    assert p.legs[7] == (0.0, 0.0) and p.parent_id(7) is None
    assert p.crossings == 0 and p.total == 0.0 == p.longest


def test_pose_sign_points_the_apex_to_the_sparse_side():
    # many points at y=0, one far at y=+10: apex (+y of the pattern) points toward it
    pts = np.array([[x, 0.0] for x in np.linspace(-1, 1, 9)] + [[0.0, 10.0]])
    pts = pts * [0.1, 1.0]
    _, axis = pattern_pose(pts)
    assert math.isclose(axis, math.pi / 2, abs_tol=1e-9)
    _, axis = pattern_pose(pts * [1.0, -1.0])
    assert math.isclose(axis, -math.pi / 2, abs_tol=1e-9)


def test_slot_centroid_sits_on_the_points_centroid_and_parents_are_consistent():
    pts = random_points(3, 25)
    p = plan(list(range(1, 26)), pts, PATTERN, "tolc")
    assert np.allclose(p.slots.mean(axis=0), pts.mean(axis=0))
    assert np.allclose(p.origin, pts.mean(axis=0))
    for v in p.ids:
        par = p.parent_id(v)
        if par is None:
            assert p.ord_of[v] == 0
        else:
            assert math.isclose(np.hypot(*(p.slot_of(v) - p.slot_of(par))), 3.5)
        d, eta = p.legs[v]
        start = pts[v - 1]
        assert np.allclose(start + d * np.array([math.cos(math.radians(eta)),
                                                 math.sin(math.radians(eta))]), p.slot_of(v))
        assert 0.0 <= eta < 360.0
    assert math.isclose(p.total, sum(d for d, _ in p.legs.values()))
    assert math.isclose(p.longest, max(d for d, _ in p.legs.values()))


# ---------------------------------------------------------------- exact optima, brute force
def _brute(cost):
    perms = np.array(list(itertools.permutations(range(len(cost)))))
    return perms, cost[np.arange(len(cost)), perms]


@settings(FAST, max_examples=120)
@given(seed=SEEDS, n=st.integers(1, 7), kind=KINDS)
def test_hungarian_and_capt_equal_the_brute_force_optimum(seed, n, kind):
    pts = random_points(seed, n, kind)
    ids = list(range(1, n + 1))
    for method, power in (("hungarian", 1), ("capt", 2)):
        p = plan(ids, pts, PATTERN, method)
        dist = np.hypot(*(p.slots[None, :, :] - pts[:, None, :]).transpose(2, 0, 1))
        _, legs = _brute(dist**power)
        best = legs.sum(axis=1).min()
        got = sum(p.legs[v][0] ** power for v in ids)
        assert got <= best * (1 + 1e-9) + 1e-9
        if method == "hungarian":       # a crossing pair could be swapped shorter
            assert p.crossings == 0 == oracle_count(pts, np.array([p.slot_of(v) for v in ids]))


@settings(FAST, max_examples=120)
@given(seed=SEEDS, n=st.integers(1, 7), kind=KINDS)
def test_bottleneck_minimises_the_longest_leg_then_the_total(seed, n, kind):
    pts = random_points(seed, n, kind)
    ids = list(range(1, n + 1))
    p = plan(ids, pts, PATTERN, "bottleneck")
    dist = np.hypot(*(p.slots[None, :, :] - pts[:, None, :]).transpose(2, 0, 1))
    _, legs = _brute(dist)
    minmax = legs.max(axis=1).min()
    assert math.isclose(p.longest, minmax, rel_tol=1e-9, abs_tol=1e-9)
    among = legs[legs.max(axis=1) <= minmax * (1 + 1e-9) + 1e-12].sum(axis=1).min()
    assert p.total <= among * (1 + 1e-9) + 1e-9


# ---------------------------------------------------------------- crossings
LEG_CASES = [  # (a0, a1, b0, b1, crosses) — Remark 1 and the touching cases
    ((0, 0), (2, 2), (0, 2), (2, 0), True),    # proper crossing
    ((0, 0), (2, 0), (1, 0), (1, 3), True),    # T-junction: b starts on a's path
    ((0, 0), (2, 0), (1, 3), (1, 0), True),    # T-junction: b ends on a's path
    ((0, 0), (2, 0), (2, 0), (3, 3), True),    # a ends where b starts (not aligned)
    ((0, 0), (2, 0), (0, 0), (0, 3), False),   # same start: the swap changes nothing
    ((0, 0), (2, 0), (3, 0), (5, 0), False),   # aligned, disjoint
    ((0, 0), (2, 0), (1, 0), (3, 0), False),   # aligned, same way, head to tail (Fig. 2B)
    ((0, 0), (3, 0), (1, 0), (2, 0), True),    # aligned, nested
    ((0, 0), (2, 0), (3, 0), (1, 0), True),    # aligned, opposed and overlapping
    ((0, 0), (1, 0), (1, 0), (2, 0), False),   # aligned, a ends where b starts
    ((0, 0), (2, 0), (1, 0), (1, 0), True),    # b parked on a's path
    ((0, 0), (0, 0), (1, 1), (1, 1), False),   # two parked vehicles
    ((0, 0), (1, 1), (2, 2), (3, 3), False),   # aligned diagonal, disjoint
    ((0, 0), (1, 0), (0, 1), (1, 1), False),   # parallel
]


@pytest.mark.parametrize("a0,a1,b0,b1,expected", LEG_CASES)
def test_crossing_definition_cases(a0, a1, b0, b1, expected):
    s, g = np.array([a0, b0], float), np.array([a1, b1], float)
    assert count_crossings(s, g) == int(expected) == oracle_count(s, g)
    assert count_crossings(s[::-1], g[::-1]) == int(expected)       # symmetric in the pair
    assert count_crossings(g, s) == int(expected)                   # and in the direction


GRID_POINTS = st.tuples(st.integers(0, 6), st.integers(0, 6))


@settings(FAST, max_examples=300)
@given(legs=st.lists(st.tuples(GRID_POINTS, GRID_POINTS), min_size=0, max_size=30))
def test_count_crossings_equals_exact_oracle_on_degenerate_integer_legs(legs):
    s = np.array([a for a, _ in legs], float).reshape(-1, 2)
    g = np.array([b for _, b in legs], float).reshape(-1, 2)
    expected = oracle_count(s, g)
    assert count_crossings(s, g, grid=False) == expected
    assert count_crossings(s, g, grid=True) == expected


@settings(FAST, max_examples=60)
@given(seed=SEEDS, n=st.integers(2, 150), length=st.floats(0.05, 3.0))
def test_count_crossings_equals_exact_oracle_on_random_legs(seed, n, length):
    rng = np.random.default_rng(seed)
    s = rng.uniform(0, 10, (n, 2))
    g = s + rng.normal(0, length, (n, 2))
    expected = oracle_count(s, g)
    assert count_crossings(s, g, grid=True) == expected
    assert count_crossings(s, g, grid=False) == expected


def test_grid_count_is_exact_across_chunks_on_a_large_case(monkeypatch):
    rng = np.random.default_rng(11)
    n = 2500
    s = rng.uniform(0, 100, (n, 2))
    g = s + rng.normal(0, 6, (n, 2))
    all_pairs = count_crossings(s, g, grid=False)
    monkeypatch.setattr(geometry, "CHUNK", 5000)
    assert count_crossings(s, g, grid=True) == all_pairs > 1000


@settings(FAST, max_examples=1500)
@given(seed=SEEDS, n=st.integers(2, 40), kind=KINDS)
def test_tolc_uncross_has_no_crossing_and_never_lengthens_tolc(seed, n, kind):
    pts = random_points(seed, n, kind)
    ids = list(range(1, n + 1))
    tolc = plan(ids, pts, PATTERN, "tolc")
    unx = plan(ids, pts, PATTERN, "tolc-uncross")
    starts = pts
    goals = np.array([unx.slot_of(v) for v in ids])
    assert unx.crossings == 0 == oracle_count(starts, goals)
    assert unx.total <= tolc.total + 1e-9
    assert tolc.crossings == oracle_count(pts, np.array([tolc.slot_of(v) for v in ids]))


@settings(FAST, max_examples=300)
@given(data=st.data(), n=st.integers(2, 25))
def test_uncross_pass_on_degenerate_integer_geometry(data, n):
    starts = np.array(data.draw(st.lists(GRID_POINTS, min_size=n, max_size=n)), float)
    goals = np.array(data.draw(st.lists(GRID_POINTS, min_size=n, max_size=n, unique=True)), float)
    perm0 = np.arange(n)
    perm, swaps = uncross(starts, goals, perm0)
    assert sorted(perm) == list(range(n))
    assert oracle_count(starts, goals[perm]) == 0
    before = np.hypot(*(goals[perm0] - starts).T).sum()
    after = np.hypot(*(goals[perm] - starts).T).sum()
    assert after <= before + 1e-9
    assert (swaps == 0) == (oracle_count(starts, goals) == 0)


@pytest.mark.parametrize("seed", range(4))
def test_uncross_clears_a_few_hundred_vehicles(seed):
    pts = random_points(seed, 300)
    ids = list(range(1, 301))
    tolc = plan(ids, pts, PATTERN, "tolc")
    unx = plan(ids, pts, PATTERN, "tolc-uncross")
    assert tolc.crossings > 0 and unx.crossings == 0
    assert unx.total < tolc.total
    hung = plan(ids, pts, PATTERN, "hungarian")
    assert hung.total <= unx.total + 1e-9 and hung.crossings == 0


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("ids,pts,method,word", [
    ([1, 1], [[0, 0], [1, 1]], "tolc", "duplicate id 1"),
    ([1, 2], [[0, 0], [float("nan"), 1]], "tolc", "non-finite position for id 2"),
    ([1, 2], [[0, 0], [math.inf, 1]], "capt", "non-finite"),
    ([], np.zeros((0, 2)), "tolc", "no vehicles"),
    ([1], [[0, 0]], "greedy", "unknown assignment method 'greedy'"),
    ([1, 2], [[0, 0]], "tolc", "2 ids but 1 positions"),
    ([1], [[0, 0, 0]], "tolc", "shape"),
])
def test_bad_input_raises_a_named_error(ids, pts, method, word):
    with pytest.raises(ValueError, match=word):
        plan(ids, np.array(pts, dtype=float), PATTERN, method)


@settings(FAST, max_examples=80)
@given(seed=SEEDS, n=st.integers(1, 60), kind=KINDS)
def test_longest_leg_floor_is_a_lower_bound_reached_by_nothing_shorter(seed, n, kind):
    pts = random_points(seed, n, kind)
    ids = list(range(1, n + 1))
    floor = longest_leg_floor(ids, pts, PATTERN)
    best = plan(ids, pts, PATTERN, "bottleneck")
    dist = np.hypot(*(best.slots[None, :, :] - pts[:, None, :]).transpose(2, 0, 1))
    assert math.isclose(floor, max(dist.min(axis=1).max(), dist.min(axis=0).max()),
                        rel_tol=1e-12, abs_tol=1e-12)
    for method in METHODS:
        assert floor <= plan(ids, pts, PATTERN, method).longest * (1 + 1e-12) + 1e-12


@pytest.mark.parametrize("seed", range(3))
def test_a_crossing_count_with_a_limit_is_the_exact_count_capped_at_it(seed):
    rng = np.random.default_rng(seed)
    for n in (10, 60, 400):
        s, g = rng.uniform(0, 10, (n, 2)), rng.uniform(0, 10, (n, 2))
        full = count_crossings(s, g)
        for limit in (1, max(1, full // 2), full, full + 1, 10**9):
            assert count_crossings(s, g, limit=limit) == min(full, limit)


@settings(FAST, max_examples=40)
@given(seed=SEEDS, n=st.integers(2, 120), length=st.floats(0.5, 8.0), limit=st.integers(1, 60))
def test_a_limited_count_is_the_exact_count_capped_at_the_limit(seed, n, length, limit):
    """``shoal plan --crossings-limit K``: min(exact, K) - whichever path answers (the
    prefix scan for dense crossings, the grid otherwise), so ``crossings_exact`` (count < K)
    is true exactly when the count is the brute-force one."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(0, 10, (n, 2))
    g = s + rng.normal(0, length, (n, 2))
    assert count_crossings(s, g, limit=limit) == min(oracle_count(s, g), limit)
