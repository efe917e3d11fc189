"""shoal.frame: least-squares common frame (docs/design.md §2) — properties on random graphs."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import connected_components

from shoal import frame
from shoal.ids import VehicleId
from shoal.rng import stream

SEEDS = range(8)


def geometric_swarm(seed: int, n: int, radius: float = 6.0, p_see: float = 0.7):
    """Random positions in a square whose camera graph (i sees j within radius, with
    probability p_see) connects everyone; returns (truth {id: xy}, directed edges)."""
    rng = stream(seed, "test-frame", n)
    side = math.sqrt(n) * radius / 1.6
    for _ in range(200):
        xy = rng.uniform(0, side, size=(n, 2))
        dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
        see = (dist < radius) & (rng.random((n, n)) < p_see)
        np.fill_diagonal(see, False)
        if connected_components(see, directed=False)[0] == 1:
            ids = [VehicleId(k + 1) for k in range(n)]
            edges = [(ids[a], ids[b]) for a, b in zip(*np.nonzero(see), strict=True)]
            return {ids[k]: xy[k] for k in range(n)}, edges
    raise AssertionError("could not draw a connected swarm")


def tables_of(truth, edges, sigma=0.0, rng=None):
    tables: dict = {}
    for i, j in edges:
        z = truth[j] - truth[i]
        if sigma:
            z = z + rng.normal(0.0, sigma, 2)
        tables.setdefault(i, []).append((j, float(z[0]), float(z[1])))
    return tables


def error_rms(sol, truth):
    """RMS position error after the best translation (the anchor is arbitrary)."""
    ids = sorted(truth)
    got = np.array([sol.positions[i] for i in ids])
    want = np.array([truth[i] for i in ids])
    d = got - want
    d -= d.mean(axis=0)
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


@pytest.mark.parametrize("seed", SEEDS)
def test_zero_noise_recovers_positions_exactly(seed):
    n = 5 + 4 * seed
    truth, edges = geometric_swarm(seed, n)
    sol = frame.solve(tables_of(truth, edges))
    anchor = min(truth)
    assert sol.anchor == anchor and sol.positions[anchor] == (0.0, 0.0)
    assert set(sol.positions) == set(truth)
    for vid, p in truth.items():
        np.testing.assert_allclose(sol.positions[vid], p - truth[anchor], atol=1e-9)
    assert sol.rms < 1e-9 and max(sol.residuals.values()) < 1e-9
    assert len(sol.residuals) == len(set(edges))


@pytest.mark.parametrize("seed", SEEDS)
def test_noise_gives_error_of_order_sigma(seed):
    n, sigma = 30, 0.1
    truth, edges = geometric_swarm(seed, n)
    sol = frame.solve(tables_of(truth, edges, sigma, stream(seed, "noise")))
    err = error_rms(sol, truth)
    assert err < 3 * sigma * math.sqrt(math.log(n))
    # and the reported residuals are of the noise's size (chi, 2 dof: mean ~ 1.25 sigma)
    assert 0.3 * sigma < sol.rms < 3 * sigma


def test_error_scales_linearly_with_sigma():
    truth, edges = geometric_swarm(3, 25)
    errs = [error_rms(frame.solve(tables_of(truth, edges, s, stream(3, "lin"))), truth)
            for s in (0.01, 0.1)]
    assert errs[1] == pytest.approx(10 * errs[0], rel=1e-6)   # same draws: LSQ is linear


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 15), shift=st.integers(0, 50))
def test_relabelling_ids_permutes_the_solution(seed, n, shift):
    truth, edges = geometric_swarm(seed, n)
    rng = stream(seed, "perm")
    noisy = tables_of(truth, edges, 0.05, rng)
    perm = rng.permutation(n) + 1 + shift
    relabel = {VehicleId(k + 1): VehicleId(int(perm[k])) for k in range(n)}
    tables2 = {relabel[i]: [(relabel[j], x, y) for j, x, y in rows] for i, rows in noisy.items()}
    a, b = frame.solve(noisy), frame.solve(tables2)
    # same geometry up to the anchor (the lowest id differs after relabelling)
    oa = np.array(a.positions[min(truth)])
    ob = np.array(b.positions[relabel[min(truth)]])
    for vid in truth:
        np.testing.assert_allclose(np.array(b.positions[relabel[vid]]) - ob,
                                   np.array(a.positions[vid]) - oa, atol=1e-8)
    assert b.rms == pytest.approx(a.rms, rel=1e-9, abs=1e-12)


def test_listing_order_of_tables_does_not_matter():
    truth, edges = geometric_swarm(5, 12)
    t = tables_of(truth, edges, 0.05, stream(5, "order"))
    rev = {i: list(reversed(rows)) for i, rows in reversed(list(t.items()))}
    a, b = frame.solve(t), frame.solve(rev)
    for vid in truth:
        np.testing.assert_allclose(a.positions[vid], b.positions[vid], atol=1e-10)


def test_seen_but_silent_vehicle_gets_a_position():
    truth = {VehicleId(1): np.array([0.0, 0.0]), VehicleId(2): np.array([2.0, 1.0]),
             VehicleId(3): np.array([-1.0, 3.0])}
    # 3 never reports a table; 1 and 2 both see it
    sol = frame.solve(tables_of(truth, [(1, 2), (2, 1), (1, 3), (2, 3)]))
    np.testing.assert_allclose(sol.positions[3], (-1.0, 3.0), atol=1e-12)


def test_both_directions_count():
    # 1 sees 2 at (1, 0), 2 sees 1 at (-3, 0): both count equally -> 2 at (2, 0)
    sol = frame.solve({1: [(2, 1.0, 0.0)], 2: [(1, -3.0, 0.0)]})
    assert sol.positions[2] == pytest.approx((2.0, 0.0))
    assert sol.residuals[(1, 2)] == pytest.approx(1.0)
    assert sol.residuals[(2, 1)] == pytest.approx(1.0)


def test_disconnected_graph_names_components():
    tables = {1: [(2, 1.0, 0.0), (4, 0.0, 1.0)], 3: [], 5: [(6, 1.0, 1.0)]}
    with pytest.raises(frame.DisconnectedError) as info:
        frame.solve(tables)
    assert info.value.components == ((1, 2, 4), (3,), (5, 6))
    assert str(info.value) == ("perception graph is not connected (Assumption 1): "
                               "components [1, 2, 4] | [3] | [5, 6]")
    assert isinstance(info.value, ValueError)


def test_member_mentioned_nowhere_is_its_own_component():
    with pytest.raises(frame.DisconnectedError) as info:
        frame.solve({1: [(2, 1.0, 0.0)]}, members=[1, 2, 7])
    assert info.value.components == ((1, 2), (7,))


def test_members_exclude_a_foreign_island():
    # a misread id 9 seen only by itself-island (8 -> 9) is outside the members' component
    sol = frame.solve({2: [(3, 1.0, 0.0)], 8: [(9, 1.0, 1.0)]}, members=[2, 3])
    assert sol.anchor == 2 and set(sol.positions) == {2, 3}
    assert sol.excluded == (8, 9)


@pytest.mark.parametrize("bad", [
    {1: [(1, 0.0, 0.0)]},                    # sees itself
    {1: [(2, float("nan"), 0.0)]},           # NaN
    {1: [(2, 1.0)]},                         # not a triple
    {},                                      # nobody
])
def test_bad_tables_get_a_clear_error(bad):
    with pytest.raises(ValueError) as info:
        frame.solve(bad)
    assert not isinstance(info.value, frame.DisconnectedError)
    assert str(info.value)


def test_single_vehicle():
    sol = frame.solve({4: []})
    assert sol.positions == {4: (0.0, 0.0)} and sol.anchor == 4 and sol.rms == 0.0


def _max_shift(a, b, ids):
    return max(float(np.hypot(*np.subtract(a.positions[i], b.positions[i]))) for i in ids)


@pytest.mark.parametrize("seed", SEEDS)
def test_robust_mode_shrugs_off_a_misread_id(seed):
    n, sigma = 20, 0.02
    truth, edges = geometric_swarm(seed, n)
    rng = stream(seed, "misread")
    clean = tables_of(truth, edges, sigma, rng)
    # vehicle i reports its sighting of j under the id of k: a gross, wrong edge
    bad = {i: list(rows) for i, rows in clean.items()}
    i = min(bad)
    j, _, _ = bad[i][0]
    # the victim k must be redundantly seen (>= 3 measurements): with fewer, the wrong edge
    # and the right one are equally credible and no estimator can tell them apart
    seen = {v: sum(v in e for e in edges) for v in truth}
    k = max((v for v in truth if seen[v] >= 3 and v != i),
            key=lambda v: np.linalg.norm(truth[v] - truth[j]))
    z = truth[j] - truth[i]
    bad[i].append((k, float(z[0]), float(z[1])))
    ref = frame.solve(clean)
    plain, robust = frame.solve(bad), frame.solve(bad, robust=True)
    gross = float(np.linalg.norm(truth[k] - truth[j]))
    assert gross > 5.0
    moved_plain = _max_shift(plain, ref, truth)
    moved_robust = _max_shift(robust, ref, truth)
    assert moved_plain > 0.1 * gross / math.sqrt(n)
    assert moved_robust < 0.2 * moved_plain
    assert moved_robust < 5 * sigma
    assert (i, k) in robust.downweighted
    assert robust.residuals[(i, k)] > 0.9 * gross   # the bad edge is left unexplained


def test_robust_equals_plain_without_noise_or_outliers():
    truth, edges = geometric_swarm(11, 15)
    t = tables_of(truth, edges)
    a, b = frame.solve(t), frame.solve(t, robust=True)
    assert _max_shift(a, b, truth) < 1e-9


def test_robust_fixed_scale_in_metres():
    truth, edges = geometric_swarm(2, 15)
    t = tables_of(truth, edges, 0.05, stream(2, "fs"))
    huge = frame.solve(t, robust=True, f_scale=1e6)    # threshold above every residual = LSQ
    assert _max_shift(huge, frame.solve(t), truth) < 1e-9
    assert huge.downweighted == ()


def test_misread_onto_an_unknown_id_is_a_harmless_leaf():
    truth, edges = geometric_swarm(4, 12)
    t = tables_of(truth, edges, 0.05, stream(4, "leaf"))
    ref = frame.solve(t, members=list(truth))
    t2 = {i: list(rows) for i, rows in t.items()}
    t2[min(t2)].append((VehicleId(99), 3.0, -2.0))
    sol = frame.solve(t2, members=list(truth))
    assert _max_shift(sol, ref, truth) < 1e-9 and sol.residuals[(min(t2), 99)] < 1e-9
    assert sol.positions[99] == pytest.approx(np.add(sol.positions[min(t2)], (3.0, -2.0)))


@pytest.mark.parametrize("n,spacing,both", [(6, 5.0, True), (6, 3.5, False), (7, 2.5, True),
                                            (12, 1.0, True)])
def test_robust_solve_of_a_noise_free_line(n, spacing, both):
    """Vehicles on a line (a tree: every edge a bridge), exact tables: the robust solve is
    the plain one and exact (it used to be reported raising a singular factor)."""
    truth = {VehicleId(v): np.array([spacing * (v - 1), 0.5 * (v % 2)]) for v in range(1, n + 1)}
    edges = [(VehicleId(i), VehicleId(j)) for i in range(1, n + 1) for j in range(1, n + 1)
             if abs(i - j) == 1 and (both or i < j)]
    t = tables_of(truth, edges)
    a, b = frame.solve(t), frame.solve(t, robust=True, members=list(truth))
    assert error_rms(b, truth) < 1e-9 and _max_shift(a, b, truth) < 1e-9


@pytest.mark.parametrize("gross", [1e2, 1e4, 1e8])
def test_gross_contradiction_on_the_only_link_does_not_break_the_factor(gross):
    """Two rigid clusters joined only by two contradictory sightings (one a gross misread):
    the redescending weights of both would vanish and split the graph numerically (splu:
    'Factor is exactly singular'); with the weight floor the solve stays finite, keeps each
    cluster exact, and splits the difference between the two sightings."""
    a = {1: (0.0, 0.0), 2: (3.0, 0.0), 3: (0.0, 3.0), 4: (3.0, 3.0)}
    b = {5: (10.0, 0.0), 6: (13.0, 0.0), 7: (10.0, 3.0), 8: (13.0, 3.0)}
    truth = {VehicleId(k): np.array(v) for k, v in {**a, **b}.items()}
    edges = [(VehicleId(i), VehicleId(j)) for g in (a, b) for i in g for j in g if i != j]
    t = tables_of(truth, edges)
    t[VehicleId(4)].append((VehicleId(5), 7.0, -3.0))
    t[VehicleId(5)].append((VehicleId(4), -7.0 + gross, 3.0))
    sol = frame.solve(t, robust=True)
    p = {k: np.array(v) for k, v in sol.positions.items()}
    assert all(np.all(np.isfinite(v)) for v in p.values())
    for g in (a, b):
        for i in g:
            for j in g:
                assert np.allclose(p[j] - p[i], truth[j] - truth[i], atol=1e-6)
    # the two sightings say p5 - p4 = (7, -3) and (7 - gross, -3): the mean of them
    assert np.allclose(p[5] - p[4], (7.0 - gross / 2, -3.0), rtol=1e-6, atol=1e-3)
