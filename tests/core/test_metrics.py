"""shoal.metrics: Table-1 formation errors, distances, t_lb (docs/design.md §9)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal import metrics
from shoal.ids import VehicleId
from shoal.pattern import make_pattern
from shoal.rng import stream


def _rot(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def placed(n, d_e, phi, axis_deg, shift, seed=0):
    """A pyramid in the world: pattern +y along axis_deg, apex at shift; vehicle ids
    shuffled over the slots.  Returns (final_xy, ord_of, parent_ord)."""
    sl = make_pattern("pyramid", d_e, phi).slots(n)
    world = sl.xy @ _rot(axis_deg - 90.0).T + np.asarray(shift)
    ids = np.random.default_rng(seed).permutation(n) + 1
    final = {VehicleId(int(ids[o])): tuple(world[o]) for o in range(n)}
    ord_of = {VehicleId(int(ids[o])): o for o in range(n)}
    return final, ord_of, sl.parent


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 40), d_e=st.floats(0.5, 10), phi=st.floats(5, 80),
       axis=st.floats(-360, 360), sx=st.floats(-1e3, 1e3), sy=st.floats(-1e3, 1e3),
       mode=st.sampled_from(metrics.AXIS_MODES))
def test_perfect_pyramid_anywhere_has_zero_error(n, d_e, phi, axis, sx, sy, mode):
    final, ord_of, parent = placed(n, d_e, phi, axis, (sx, sy), seed=n)
    fe = metrics.formation_errors(final, ord_of, parent, axis, d_e, phi, axis=mode)
    assert fe.pairs == n - 1 == len(fe.per_child)
    assert fe.max_rel_distance_error < 1e-9 and fe.max_rel_angle_error < 1e-6
    for ce in fe.per_child:
        assert ce.d_re == pytest.approx(d_e) and ce.phi_re_deg == pytest.approx(phi, abs=1e-5)
        assert ord_of[ce.parent_id] == parent[ord_of[ce.id]]


def _leaf(parent):
    has_kid = {p for p in parent if p is not None}
    return max(o for o in range(len(parent)) if o not in has_kid)


@pytest.mark.parametrize("seed", range(6))
def test_radial_and_angular_perturbations_give_the_closed_form(seed):
    rng = stream(seed, "metrics")
    n, d_e, phi = int(rng.integers(3, 30)), float(rng.uniform(1, 5)), float(rng.uniform(10, 60))
    axis = float(rng.uniform(-180, 180))
    final, ord_of, parent = placed(n, d_e, phi, axis, rng.uniform(-50, 50, 2), seed)
    holder = {o: v for v, o in ord_of.items()}
    leaf = _leaf(parent)
    c, p = np.array(final[holder[leaf]]), np.array(final[holder[parent[leaf]]])
    # radial: move the leaf away from its parent by delta
    delta = float(rng.uniform(-0.4, 0.4)) * d_e
    moved = dict(final)
    moved[holder[leaf]] = tuple(c + delta * (c - p) / np.linalg.norm(c - p))
    fe = metrics.formation_errors(moved, ord_of, parent, axis, d_e, phi)
    by_id = {ce.id: ce for ce in fe.per_child}
    assert by_id[holder[leaf]].rel_d == pytest.approx(delta / d_e, abs=1e-9)
    assert by_id[holder[leaf]].rel_phi == pytest.approx(0.0, abs=1e-7)
    assert fe.max_rel_distance_error == pytest.approx(abs(delta) / d_e, abs=1e-9)
    # angular: swing the leaf about its parent by gamma (< phi), towards the axis
    gamma = float(rng.uniform(0.05, 0.9)) * phi
    ideal = metrics.ideal_vectors(parent, d_e, phi)[leaf]
    sign = 1.0 if ideal[0] > 0 else -1.0        # right-front parent: turn counter-clockwise
    v = _rot(sign * gamma) @ (p - c)
    swung = dict(final)
    swung[holder[leaf]] = tuple(p - v)
    fe = metrics.formation_errors(swung, ord_of, parent, axis, d_e, phi)
    ce = {ce.id: ce for ce in fe.per_child}[holder[leaf]]
    assert ce.rel_d == pytest.approx(0.0, abs=1e-9)
    assert ce.phi_re_deg == pytest.approx(phi - gamma, abs=1e-7)
    assert ce.rel_phi == pytest.approx(-gamma / phi, abs=1e-9)
    assert fe.max_rel_angle_error == pytest.approx(gamma / phi, abs=1e-9)


@pytest.mark.parametrize("eps_deg", [-7.0, 3.0, 12.0])
def test_rotated_formation_plan_axis_sees_it_fitted_axis_does_not(eps_deg):
    n, d_e, phi, axis = 10, 3.5, 30.0, 37.0
    final, ord_of, parent = placed(n, d_e, phi, axis + eps_deg, (4.0, -2.0))
    plan = metrics.formation_errors(final, ord_of, parent, axis, d_e, phi)
    fit = metrics.formation_errors(final, ord_of, parent, axis, d_e, phi, axis="fitted")
    assert plan.max_rel_distance_error < 1e-9 and fit.max_rel_distance_error < 1e-9
    assert plan.max_rel_angle_error == pytest.approx(abs(eps_deg) / phi, abs=1e-9)
    assert fit.max_rel_angle_error < 1e-7 and fit.axis_deg == pytest.approx(axis + eps_deg)


def test_unheld_parent_slots_and_lost_vehicles_are_skipped():
    final, ord_of, parent = placed(6, 2.0, 30.0, 90.0, (0.0, 0.0))
    holder = {o: v for v, o in ord_of.items()}
    ord_of = dict(ord_of)
    ord_of[holder[1]] = None                        # slot 1 lost: its children are skipped
    fe = metrics.formation_errors(final, ord_of, parent, 90.0, 2.0, 30.0)
    kids_of_1 = {o for o, p in enumerate(parent) if p == 1}
    assert {ord_of[ce.id] for ce in fe.per_child} == set(range(2, 6)) - kids_of_1
    single = metrics.formation_errors({VehicleId(1): (0.0, 0.0)}, {VehicleId(1): 0}, (None,),
                                      90.0, 2.0, 30.0)
    assert single.pairs == 0 and single.max_rel_angle_error == 0.0


def test_bad_input_is_named():
    final, ord_of, parent = placed(3, 2.0, 30.0, 90.0, (0.0, 0.0))
    v1, v2 = sorted(ord_of)[:2]
    with pytest.raises(ValueError, match="held by both"):
        metrics.formation_errors(final, {**ord_of, v2: ord_of[v1]}, parent, 90, 2.0, 30.0)
    with pytest.raises(ValueError, match="no finite final position"):
        metrics.formation_errors({v1: final[v1]}, ord_of, parent, 90, 2.0, 30.0)
    with pytest.raises(ValueError, match="outside"):
        metrics.formation_errors(final, {**ord_of, v1: 7}, parent, 90, 2.0, 30.0)
    with pytest.raises(ValueError, match="phi_e"):
        metrics.formation_errors(final, ord_of, parent, 90, 2.0, 95.0)


@settings(max_examples=50, deadline=None)
@given(t=st.integers(0, 30), seed=st.integers(0, 1000), theta=st.floats(0, 360))
def test_distances_additive_and_rigid_invariant(t, seed, theta):
    tr = np.random.default_rng(seed).normal(0, 5, (t, 2))
    d = metrics.distances_travelled({VehicleId(1): tr})[1]
    if t < 2:
        assert d == 0.0
        return
    k = t // 2
    parts = metrics.distances_travelled({VehicleId(1): tr[:k + 1], VehicleId(2): tr[k:]})
    assert d == pytest.approx(parts[1] + parts[2])
    moved = metrics.distances_travelled({VehicleId(1): tr @ _rot(theta).T + 7.0})[1]
    assert moved == pytest.approx(d)
    assert d >= np.linalg.norm(tr[-1] - tr[0]) - 1e-9          # never below the chord


def test_distances_bad_track():
    with pytest.raises(ValueError, match="track of 3"):
        metrics.distances_travelled({VehicleId(3): np.array([[0.0, np.nan], [1.0, 1.0]])})


def test_t_lower_bound_arithmetic():
    # 24 frames at 15 deg, 30 deg/s, 0.2 s a frame: 23 * 0.5 + 24 * 0.2 = 16.3 s
    scan = metrics.scan_time(30.0, 15.0, 0.2)
    assert scan == pytest.approx(16.3)
    # + 64 bytes at 500 bit/s (1.024 s) + 12 m at 0.5 m/s (24 s)
    t = metrics.t_lower_bound(scan_s=scan, table_bytes=64, bitrate_bps=500.0,
                              longest_leg_m=12.0, v_max=0.5)
    assert t == pytest.approx(16.3 + 1.024 + 24.0)
    assert metrics.scan_time(30.0) == pytest.approx(345.0 / 30.0)
    assert metrics.scan_time(10.0, 90.0) == pytest.approx(27.0)   # 4 frames, 3 turns


@pytest.mark.parametrize("kw", [dict(bitrate_bps=0.0), dict(v_max=-1.0), dict(scan_s=math.nan),
                                dict(table_bytes=-3)])
def test_t_lower_bound_rejects_bad_values(kw):
    args = dict(scan_s=1.0, table_bytes=10, bitrate_bps=500.0, longest_leg_m=3.0, v_max=0.5)
    with pytest.raises(ValueError):
        metrics.t_lower_bound(**{**args, **kw})


@settings(max_examples=40, deadline=None)
@given(n=st.integers(3, 21), d_e=st.floats(0.5, 10), phi=st.floats(5, 80),
       axis=st.floats(-360, 360), pick=st.integers(0, 100))
def test_a_child_mirrored_across_its_parents_axis_is_flagged_though_the_fold_hides_it(
        n, d_e, phi, axis, pick):
    """Mirror one child across the line through its parent along the axis: the unsigned
    angle (Table 1's) is unchanged, exactly phi_e; the signed one is -phi_e (rel -2) and
    the child is flagged; every other child is on its side with signed == unsigned."""
    final, ord_of, parent = placed(n, d_e, phi, axis, (3.0, -2.0), seed=n)
    holder = {o: v for v, o in ord_of.items()}
    kid = 1 + pick % (n - 1)
    p = np.asarray(final[holder[parent[kid]]])
    c = np.asarray(final[holder[kid]])
    u = np.array([math.cos(math.radians(axis)), math.sin(math.radians(axis))])
    rel = c - p
    final[holder[kid]] = tuple(p + 2 * (rel @ u) * u - rel)  # reflection across the axis line
    fe = metrics.formation_errors(final, ord_of, parent, axis, d_e, phi)
    mine = next(e for e in fe.per_child if e.id == holder[kid])
    assert abs(mine.rel_phi) < 1e-6 and abs(mine.rel_d) < 1e-9
    assert mine.wrong_side and mine.rel_phi_signed == pytest.approx(-2.0, abs=1e-6)
    assert mine.phi_re_signed_deg == pytest.approx(-phi, abs=1e-4)
    others = [e for e in fe.per_child if e.id != holder[kid]]
    # a grandchild of the mirrored one may now be off (its parent moved); never mirrored
    assert fe.wrong_side == 1 + sum(e.wrong_side for e in others)
    for e in others:
        if not e.wrong_side:
            assert e.rel_phi_signed == pytest.approx(e.rel_phi, abs=1e-9)
    assert all(not e.wrong_side for e in others if e.parent_id != holder[kid])
