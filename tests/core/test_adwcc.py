"""shoal.adwcc: eqs. 6-8 and Alg. 2 — weights, beta, alpha, sign, convergence, stop rules."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm
from scipy.optimize import brentq

from shoal import adwcc, loopsim
from shoal.pattern import make_pattern
from shoal.rng import stream

D_E, PHI = 3.5, 30.0
SLOTS = make_pattern("pyramid", D_E, PHI).slots(10).xy
EPS = 0.05 * D_E
R_LEN = 0.55
#: (own ord, camera radius) cases: a full neighbourhood and sparse ones
CASES = [(4, 2.0 * D_E), (4, 1.1 * D_E), (9, 1.1 * D_E), (0, 1.1 * D_E), (7, 1.5 * D_E)]

ords_st = st.lists(st.integers(0, 60), min_size=1, max_size=9, unique=True)
qc_st = st.floats(1.0, 1e3)


def _a(u, v, q, c):
    return (v - u) * q if u < v else c


def _laplacian(ords, q, c, edges):
    k = len(ords)
    a = np.zeros((k, k))
    for u in range(k):
        for v in range(k):
            if u != v and (edges == "complete" or 0 in (u, v)):
                a[u, v] = _a(ords[u], ords[v], q, c)
    return np.diag(a.sum(1)) - a


# ---------------------------------------------------------------- weights (eq. 8)
@settings(max_examples=200, deadline=None)
@given(ords=ords_st, q=qc_st, c=qc_st, edges=st.sampled_from(adwcc.EDGE_MODES))
def test_weights_are_a_distribution_and_the_left_null_vector(ords, q, c, edges):
    own, nb = ords[0], ords[1:]
    pi_i, w = adwcc.link_weights(own, nb, q, c, edges=edges)
    pi = np.concatenate([[pi_i], w])
    assert len(w) == len(nb)
    assert np.all(pi >= 0) and pi.sum() == pytest.approx(1.0, abs=1e-12)
    lap = _laplacian(ords, q, c, edges)
    assert np.allclose(pi @ lap, 0.0, atol=1e-9 * max(1.0, np.abs(lap).max()))


@settings(max_examples=200, deadline=None)
@given(ords=ords_st, q=qc_st, c=qc_st)
def test_star_weights_match_the_closed_form(ords, q, c):
    # star: pi_j a_ji = pi_i a_ij, so pi_j / pi_i = a_ij / a_ji
    own, nb = ords[0], ords[1:]
    pi_i, w = adwcc.link_weights(own, nb, q, c)
    ratio = np.array([_a(own, j, q, c) / _a(j, own, q, c) for j in nb])
    np.testing.assert_allclose(w, pi_i * ratio, rtol=1e-8, atol=1e-14)


@settings(max_examples=100, deadline=None)
@given(ords=ords_st, q=qc_st, c=qc_st, edges=st.sampled_from(adwcc.EDGE_MODES),
       seed=st.integers(0, 2**31))
def test_weights_do_not_depend_on_listing_order(ords, q, c, edges, seed):
    own, nb = ords[0], ords[1:]
    perm = np.random.default_rng(seed).permutation(len(nb))
    a_own, a = adwcc.link_weights(own, nb, q, c, edges=edges)
    b_own, b = adwcc.link_weights(own, [nb[k] for k in perm], q, c, edges=edges)
    assert a_own == pytest.approx(b_own, rel=1e-9)
    np.testing.assert_allclose(b, a[perm], rtol=1e-8, atol=1e-15)


def test_weights_equal_the_limit_of_the_transition_matrix():
    # eq. 8 literally, on a small case: lim e^{-L t} = 1 pi^T
    ords, q, c = [3, 1, 4, 6], 1.0, 1.0
    for edges in adwcc.EDGE_MODES:
        pi_i, w = adwcc.link_weights(ords[0], ords[1:], q, c, edges=edges)
        limit = expm(-_laplacian(ords, q, c, edges) * 200.0)
        np.testing.assert_allclose(limit, np.outer(np.ones(4), [pi_i, *w]), atol=1e-9)


def test_weights_bad_input():
    with pytest.raises(ValueError):
        adwcc.link_weights(2, [2, 3], 1.0, 1.0)          # own ord among neighbours
    with pytest.raises(ValueError):
        adwcc.link_weights(2, [3, 3], 1.0, 1.0)          # duplicate
    with pytest.raises(ValueError):
        adwcc.link_weights(2, [3], 0.0, 1.0)             # q must be positive
    assert adwcc.link_weights(5, [], 1.0, 1.0)[0] == 1.0


# ---------------------------------------------------------------- beta, alpha (eq. 7)
vec = st.floats(-1e4, 1e4, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(e=st.lists(st.tuples(vec, vec), min_size=1, max_size=8),
       h=st.one_of(st.none(), st.tuples(vec, vec)), mode=st.sampled_from(adwcc.BETA_MODES))
def test_beta_in_range(e, h, mode):
    b = adwcc.beta(np.array(e), None if h is None else np.array(h), mode=mode)
    assert b.shape == (len(e),) and np.all(np.isfinite(b))
    assert np.all((b >= 0) & (b <= 0.5 + 1e-15))


def test_beta_peaks_at_half():
    x = np.linspace(0, 20, 20001)
    b = adwcc.beta(np.column_stack([x, np.zeros_like(x)]), np.array([1.0, 0.0]), mode="paper")
    assert b.max() == pytest.approx(0.5, abs=1e-12) and x[b.argmax()] == pytest.approx(1.0)
    # cosine reading: 0.5 when aligned at any length, 0 when orthogonal
    long = np.array([[7.0, 0.0], [0.0, 7.0], [0.01, 0.0]])
    np.testing.assert_allclose(adwcc.beta(long, np.array([2.0, 0.0]), mode="cosine"),
                               [0.5, 0.0, 0.5], atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(e=st.lists(st.tuples(vec, vec), min_size=1, max_size=5), h=st.tuples(vec, vec),
       s=st.floats(-100, 100).filter(lambda s: abs(s) > 1e-3))
def test_beta_uses_only_the_direction_of_e_hat(e, h, s):
    e, h = np.array(e), np.array(h)
    if np.hypot(*h) < 1e-6:
        return
    for mode in adwcc.BETA_MODES:
        np.testing.assert_allclose(adwcc.beta(e, h, mode=mode), adwcc.beta(e, s * h, mode=mode),
                                   atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(d=st.lists(st.floats(0, 1e4), min_size=1, max_size=10), r=st.floats(1e-3, 100))
def test_alpha_in_range_and_zero_beyond_2r(d, r):
    d = np.array(d)
    a = adwcc.alpha(d, r)
    assert np.all((a >= -1) & (a <= 0))
    assert np.all(a[d >= 2 * r] == 0)
    assert np.all(a[d < 2 * r] < 0)


def test_alpha_endpoints_and_monotone():
    d = np.linspace(0, 2 * R_LEN, 101)
    a = adwcc.alpha(d, R_LEN)
    assert a[0] == -1.0 and a[-1] == 0.0 and np.all(np.diff(a) > 0)


# ---------------------------------------------------------------- eq. 6: sign, obstacles
def _exact(own, p, nb):
    measured = {o: tuple(SLOTS[o] - p) for o in nb}
    expected = {o: tuple(SLOTS[o] - SLOTS[own]) for o in nb}
    return measured, expected


@settings(max_examples=200, deadline=None)
@given(own=st.integers(0, 9), dx=st.floats(-8, 8), dy=st.floats(-8, 8),
       mode=st.sampled_from(adwcc.BETA_MODES))
def test_step_points_at_the_slot_and_reduces_the_error(own, dx, dy, mode):
    off = np.array([dx, dy])
    if np.hypot(*off) < 1e-3:
        return
    p = SLOTS[own] + off
    nb = loopsim.neighbours_within(SLOTS, own, 1.5 * D_E)
    u = adwcc.update(own, *_exact(own, p, nb), np.zeros((0, 2)), None, r=R_LEN, eps_tr=EPS,
                     beta_mode=mode)
    np.testing.assert_allclose(u.error, SLOTS[own] - p, atol=1e-9)  # the undamped estimate
    assert np.hypot(*(p + u.step - SLOTS[own])) < np.hypot(*off)     # a step toward the slot
    cross = u.step[0] * off[1] - u.step[1] * off[0]
    assert abs(cross) < 1e-9 * max(1.0, np.hypot(*off) ** 2) and u.step @ off <= 0


@settings(max_examples=100, deadline=None)
@given(theta=st.floats(0, 2 * math.pi), seed=st.integers(0, 1000),
       mode=st.sampled_from(adwcc.BETA_MODES))
def test_update_is_rotation_equivariant(theta, seed, mode):
    rng = np.random.default_rng(seed)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    meas = {o: rng.normal(0, 4, 2) for o in (1, 3, 6)}
    exp_ = {o: rng.normal(0, 4, 2) for o in (1, 3, 6)}
    obs, hat = rng.normal(0, 0.8, (3, 2)), rng.normal(0, 1, 2)
    a = adwcc.update(4, meas, exp_, obs, hat, r=R_LEN, eps_tr=EPS, beta_mode=mode)
    b = adwcc.update(4, {o: rot @ v for o, v in meas.items()}, {o: rot @ v for o, v in exp_.items()},
                     obs @ rot.T, rot @ hat, r=R_LEN, eps_tr=EPS, beta_mode=mode)
    np.testing.assert_allclose(b.step, rot @ a.step, atol=1e-9)
    np.testing.assert_allclose(b.error, rot @ a.error, atol=1e-9)


def test_update_does_not_depend_on_mapping_order():
    rng = np.random.default_rng(3)
    meas = {o: tuple(rng.normal(0, 3, 2)) for o in (0, 2, 5, 7)}
    exp_ = {o: tuple(rng.normal(0, 3, 2)) for o in (7, 5, 2, 0)}
    a = adwcc.update(3, meas, exp_, np.zeros((0, 2)), (1.0, 0.5), r=R_LEN, eps_tr=EPS)
    b = adwcc.update(3, dict(reversed(meas.items())), dict(reversed(exp_.items())),
                     np.zeros((0, 2)), (1.0, 0.5), r=R_LEN, eps_tr=EPS)
    np.testing.assert_array_equal(a.step, b.step)
    assert a.neighbours == b.neighbours == (0, 2, 5, 7)


@pytest.mark.parametrize("seed", range(10))
def test_obstacle_term_pushes_away_inside_2r_and_is_zero_beyond(seed):
    rng = stream(seed, "obstacle")
    own = 4
    nb = loopsim.neighbours_within(SLOTS, own, 1.5 * D_E)
    meas, exp_ = _exact(own, SLOTS[own], nb)          # at the slot: no neighbour error
    ang = rng.uniform(0, 2 * math.pi)
    u_dir = np.array([math.cos(ang), math.sin(ang)])
    for d in rng.uniform(0.01, 2 * R_LEN, 5):
        u = adwcc.update(own, meas, exp_, (d * u_dir)[None], None, r=R_LEN, eps_tr=EPS)
        assert u.step @ u_dir < 0                       # away from the obstacle
        assert abs(u.step[0] * u_dir[1] - u.step[1] * u_dir[0]) < 1e-12
        assert np.hypot(*u.step) == pytest.approx(d * (2 * R_LEN - d) / (2 * R_LEN))
    for d in rng.uniform(2 * R_LEN, 20.0, 5):
        u = adwcc.update(own, meas, exp_, (d * u_dir)[None], None, r=R_LEN, eps_tr=EPS)
        assert np.all(u.step == 0) and np.all(u.alphas == 0)


def test_no_neighbour_never_stops():
    u = adwcc.update(2, {7: (1.0, 1.0)}, {3: (0.0, 1.0)}, np.zeros((0, 2)), None,
                     r=R_LEN, eps_tr=EPS, stop_rule="paper")
    assert not u.stop and u.neighbours == () and np.all(u.step == 0)


@pytest.mark.parametrize("kw", [
    dict(measured={1: (1.0, 0.0, 5.0), 2: (0.0, 1.0, 5.0)}),     # 3-vectors
    dict(measured={1: (float("nan"), 0.0), 2: (0.0, 1.0)}),
    dict(obstacles=np.zeros((2, 3))),
    dict(e_hat_prev=np.ones(3)),
])
def test_malformed_input_is_a_clear_error(kw):
    args = dict(own_ord=0, measured={1: (1.0, 0.0), 2: (0.0, 1.0)},
                expected={1: (1.0, 0.0), 2: (0.0, 1.0)}, obstacles=np.zeros((0, 2)),
                e_hat_prev=None)
    with pytest.raises(ValueError):
        adwcc.update(**{**args, **kw}, r=R_LEN, eps_tr=EPS)


def test_bad_stop_rule_and_mode():
    with pytest.raises(ValueError, match="stop_rule"):
        adwcc.update(0, {1: (1.0, 0.0)}, {1: (1.0, 0.0)}, np.zeros((0, 2)), None,
                     r=R_LEN, eps_tr=EPS, stop_rule="never")
    with pytest.raises(ValueError, match="beta"):
        adwcc.beta(np.ones((1, 2)), None, mode="linear")


# ---------------------------------------------------------------- Alg. 2 loops
def _starts(seed, radius, count=4):
    rng = stream(seed, "start")
    ang = rng.uniform(0, 2 * math.pi, count)
    rad = radius * np.sqrt(rng.uniform(0.05, 1.0, count))
    return np.column_stack([np.cos(ang), np.sin(ang)]) * rad[:, None]


def _paper_stop_radius(own, nb, mode):
    """Largest residual x <= 1 m at which the paper test can stop with exact data:
    all e_ij equal, so |step| = S beta(x) x, increasing on [0, 1] for beta_mode="paper"."""
    s = adwcc.link_weights(own, nb, 1.0, 1.0)[1].sum()
    if mode == "cosine":
        return EPS / (0.5 * s)
    f = lambda x: s * x * adwcc.beta(np.array([[x, 0.0]]), np.array([1.0, 0.0]),  # noqa: E731
                                     mode="paper")[0] - EPS
    return brentq(f, 1e-9, 1.0)


def _paper_stall_radius(own, nb):
    """Distance beyond which the printed beta makes |step| < eps_tr (exact data): the far
    root of S x beta(x) = eps_tr; the paper's loop cannot start from beyond it."""
    s = adwcc.link_weights(own, nb, 1.0, 1.0)[1].sum()
    f = lambda x: s * x * adwcc.beta(np.array([[x, 0.0]]), np.array([1.0, 0.0]),  # noqa: E731
                                     mode="paper")[0] - EPS
    return brentq(f, 1.0, 100.0)


@pytest.mark.parametrize("mode", adwcc.BETA_MODES)
@pytest.mark.parametrize("rule", adwcc.STOP_RULES)
@pytest.mark.parametrize("own,cam", CASES)
def test_converges_to_the_slot_with_exact_measurements(own, cam, rule, mode):
    nb = loopsim.neighbours_within(SLOTS, own, cam)
    bound = EPS if rule == "bounded" else _paper_stop_radius(own, nb, mode)
    # any start for the cosine reading; inside the printed beta's basin (~1.6 d_e) otherwise
    radius = 30.0 if mode == "cosine" else 0.95 * _paper_stall_radius(own, nb)
    for seed in range(3):
        for off in _starts(seed, radius):
            run = loopsim.simulate(adwcc.update, own, SLOTS[own] + off, SLOTS, nb, max_loops=200,
                                   r=R_LEN, eps_tr=EPS, stop_rule=rule, beta_mode=mode)
            assert run.stopped, (own, cam, off, run.residual)
            assert run.residual < bound
            dist = np.hypot(*(run.path - SLOTS[own]).T)
            assert np.all(np.diff(dist) < 0)              # every loop gets closer


def test_paper_beta_stalls_far_from_the_slot():
    # documented limitation (docs/adwcc.md): beyond ~6 m the printed beta makes the step
    # smaller than eps_tr, so the paper's stop test fires at once, far from the slot
    own = 4
    nb = loopsim.neighbours_within(SLOTS, own, 2 * D_E)
    run = loopsim.simulate(adwcc.update, own, SLOTS[own] + (10.0, 0.0), SLOTS, nb,
                           r=R_LEN, eps_tr=EPS, stop_rule="paper", beta_mode="paper")
    assert run.stopped and run.loops == 1 and run.residual == pytest.approx(10.0)
    cos = loopsim.simulate(adwcc.update, own, SLOTS[own] + (10.0, 0.0), SLOTS, nb,
                           r=R_LEN, eps_tr=EPS, stop_rule="paper", beta_mode="cosine")
    assert cos.stopped and cos.residual < _paper_stop_radius(own, nb, "cosine")


@pytest.mark.parametrize("mode", adwcc.BETA_MODES)
@pytest.mark.parametrize("own,cam", [(4, 2.0 * D_E), (4, 1.1 * D_E), (9, 1.1 * D_E)])
def test_with_paper_noise_the_bounded_rule_ends_closer(own, cam, mode):
    nb = loopsim.neighbours_within(SLOTS, own, cam)
    res = {}
    for rule in adwcc.STOP_RULES:
        out = []
        for seed in range(30):
            off = _starts(seed, 5.0, 1)[0]
            run = loopsim.simulate(adwcc.update, own, SLOTS[own] + off, SLOTS, nb,
                                   rng=stream(seed, "noise", own), img_frac=0.1, move_frac=0.1,
                                   d_e=D_E, phi_e_deg=PHI, max_loops=200, r=R_LEN, eps_tr=EPS,
                                   stop_rule=rule, beta_mode=mode)
            assert run.stopped
            out.append(run.residual)
        res[rule] = np.array(out)
    assert res["bounded"].mean() < 0.8 * res["paper"].mean()
    assert np.median(res["bounded"]) < np.median(res["paper"])


def test_the_library_defaults_are_the_scenarios():
    """adwcc.update / consensus.update / adwcc.beta default to the policies a scenario gets
    when it leaves strategy.stop_rule and strategy.beta out ("mean", "cosine")."""
    import inspect

    from shoal import consensus, policy
    from shoal.scenario import Strategy

    st = Strategy()
    upd = inspect.signature(adwcc.update).parameters
    assert upd["stop_rule"].default == policy.stop_rule(st.stop_rule)
    assert upd["beta_mode"].default == policy.beta(st.beta)
    assert inspect.signature(adwcc.beta).parameters["mode"].default == policy.beta(st.beta)
    assert inspect.signature(consensus.update).parameters["stop_rule"].default \
        == policy.stop_rule(st.stop_rule)
