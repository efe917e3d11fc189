"""shoal.consensus: the uniform-weight discrete consensus baseline (docs/design.md §8)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal import adwcc, consensus, loopsim
from shoal.pattern import make_pattern
from shoal.rng import stream

D_E, PHI = 3.5, 30.0
SLOTS = make_pattern("pyramid", D_E, PHI).slots(10).xy
EPS = 0.05 * D_E
R_LEN = 0.55
CASES = [(4, 2.0 * D_E), (4, 1.1 * D_E), (9, 1.1 * D_E), (0, 1.1 * D_E), (7, 1.5 * D_E)]


def _starts(seed, radius, count=4):
    rng = stream(seed, "start")
    ang = rng.uniform(0, 2 * math.pi, count)
    rad = radius * np.sqrt(rng.uniform(0.05, 1.0, count))
    return np.column_stack([np.cos(ang), np.sin(ang)]) * rad[:, None]


@given(k=st.integers(0, 50))
def test_uniform_weights(k):
    own, w = consensus.uniform_weights(k)
    assert own == pytest.approx(1 / (k + 1)) and np.all(w == own)
    assert own + w.sum() == pytest.approx(1.0)


@settings(max_examples=100, deadline=None)
@given(own=st.integers(0, 9), dx=st.floats(-20, 20), dy=st.floats(-20, 20))
def test_exact_step_is_the_consensus_fraction_of_the_error(own, dx, dy):
    p = SLOTS[own] + np.array([dx, dy])
    nb = loopsim.neighbours_within(SLOTS, own, 1.5 * D_E)
    meas = {o: tuple(SLOTS[o] - p) for o in nb}
    exp_ = {o: tuple(SLOTS[o] - SLOTS[own]) for o in nb}
    u = consensus.update(own, meas, exp_, np.zeros((0, 2)), None, r=R_LEN, eps_tr=EPS, q=3.0)
    k = len(nb)
    np.testing.assert_allclose(u.step, k / (k + 1) * (SLOTS[own] - p), atol=1e-9)
    np.testing.assert_allclose(u.error, SLOTS[own] - p, atol=1e-9)
    assert u.own_share == pytest.approx(1 / (k + 1))


def test_listing_order_does_not_matter():
    rng = np.random.default_rng(1)
    meas = {o: tuple(rng.normal(0, 3, 2)) for o in (0, 2, 5)}
    exp_ = {o: tuple(rng.normal(0, 3, 2)) for o in (5, 2, 0)}
    a = consensus.update(3, meas, exp_, np.zeros((0, 2)), None, r=R_LEN, eps_tr=EPS)
    b = consensus.update(3, dict(reversed(meas.items())), exp_, np.zeros((0, 2)), None,
                         r=R_LEN, eps_tr=EPS)
    np.testing.assert_allclose(a.step, b.step, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_same_obstacle_term_as_adwcc(seed):
    rng = stream(seed, "obs")
    obs = rng.uniform(-1.5, 1.5, (6, 2))
    meas = {1: (1.0, 2.0), 2: (-1.0, 2.0)}
    exp_ = {1: (1.0, 2.0), 2: (-1.0, 2.0)}
    c = consensus.update(3, meas, exp_, obs, None, r=R_LEN, eps_tr=EPS)
    a = adwcc.update(3, meas, exp_, obs, None, r=R_LEN, eps_tr=EPS)
    np.testing.assert_allclose(c.step, a.step, atol=1e-12)
    np.testing.assert_allclose(c.alphas, a.alphas)
    near = np.hypot(*obs.T) < 2 * R_LEN
    if near.any():
        assert np.all(c.alphas[near] < 0)


@pytest.mark.parametrize("rule", adwcc.STOP_RULES)
@pytest.mark.parametrize("own,cam", CASES)
def test_converges_from_any_start_and_needs_no_more_loops_than_adwcc(own, cam, rule):
    nb = loopsim.neighbours_within(SLOTS, own, cam)
    k = len(nb)
    # with exact data |step| = k/(k+1) |e|: the paper test stops below eps (k+1)/k
    bound = EPS if rule == "bounded" else EPS * (k + 1) / k
    for seed in range(3):
        for off in _starts(seed, 30.0):
            run = loopsim.simulate(consensus.update, own, SLOTS[own] + off, SLOTS, nb,
                                   max_loops=200, r=R_LEN, eps_tr=EPS, stop_rule=rule)
            assert run.stopped and run.residual < bound
            assert np.all(np.diff(np.hypot(*(run.path - SLOTS[own]).T)) < 0)
            if rule == "bounded":
                # both stop at |e| < eps; consensus contracts by 1/(k+1) <= 1/2 a loop,
                # ADWCC by 1 - sum(w beta) >= 1/2 (beta <= 0.5, sum w < 1)
                ref = loopsim.simulate(adwcc.update, own, SLOTS[own] + off, SLOTS, nb,
                                       max_loops=200, r=R_LEN, eps_tr=EPS, stop_rule=rule,
                                       beta_mode="cosine")
                assert run.loops <= ref.loops


@pytest.mark.parametrize("controller", [consensus.update, adwcc.update])
@pytest.mark.parametrize("own,cam", [(4, 2.0 * D_E), (9, 1.1 * D_E)])
def test_bounded_rule_residual_is_bounded_by_the_noise(controller, own, cam):
    # at the stop |estimate| < eps and the estimate is the truth plus a mean of per-neighbour
    # perception errors, each at most img_frac d_e (range) + rho img_frac phi_e (bearing)
    nb = loopsim.neighbours_within(SLOTS, own, cam)
    rho = max(np.hypot(*(SLOTS[o] - SLOTS[own])) for o in nb) + 5.0
    worst = EPS + 0.1 * D_E + rho * 0.1 * math.radians(PHI)
    for seed in range(20):
        off = _starts(seed, 4.0, 1)[0]
        run = loopsim.simulate(controller, own, SLOTS[own] + off, SLOTS, nb,
                               rng=stream(seed, "noise", own), img_frac=0.1, move_frac=0.1,
                               d_e=D_E, phi_e_deg=PHI, max_loops=200, r=R_LEN, eps_tr=EPS)
        assert run.stopped and run.residual < worst


def test_bad_gain():
    with pytest.raises(ValueError, match="gain"):
        consensus.update(0, {}, {}, np.zeros((0, 2)), None, r=R_LEN, eps_tr=EPS, gain=2.0)
