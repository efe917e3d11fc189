"""The smallest move of a pattern off the hulls that hold no slot (shoal.clearing): a
brute-force oracle on small cases, exact zero when nothing is in the way, order invariance."""

import numpy as np
import pytest

from shoal.clearing import clear_offset
from shoal.pattern import make_pattern

R = 1.6


def gaps(slots, hulls, t):
    s = np.asarray(slots) + t
    h = np.asarray(hulls)
    return np.hypot(*(s[:, None, :] - h[None, :, :]).transpose(2, 0, 1))


def oracle_norm(slots, hulls, r, step=0.01, angles=720):
    """The least norm of a feasible offset on a polar grid (radius step ``step``)."""
    a = np.linspace(0, 2 * np.pi, angles, endpoint=False)
    dirs = np.column_stack([np.cos(a), np.sin(a)])
    for rho in np.arange(0.0, 4 * r + len(hulls) * 2 * r, step):
        t = rho * dirs if rho > 0 else np.zeros((1, 2))
        s = np.asarray(slots)[None, :, :] + t[:, None, :]
        g = np.hypot(*(s[:, :, None, :] - np.asarray(hulls)[None, None]).transpose(3, 0, 1, 2))
        if np.any(g.reshape(len(t), -1).min(axis=1) >= r):
            return rho
    raise AssertionError("no feasible offset on the grid")


def pyramid(n, d_e=3.5):
    xy = make_pattern("pyramid", d_e, 30.0).slots(n).xy
    return xy - xy.mean(axis=0)


@pytest.mark.parametrize("seed", range(12))
def test_offset_is_feasible_and_minimal_against_a_grid_oracle(seed):
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 7)), int(rng.integers(1, 4))
    slots = pyramid(n)
    # hulls on or next to slots (the case of a kill), some in between
    hulls = slots[rng.integers(0, n, m)] + rng.uniform(-1.2, 1.2, (m, 2))
    t = clear_offset(slots, hulls, R)
    assert gaps(slots, hulls, t).min() >= R - 1e-6
    best = oracle_norm(slots, hulls, R)
    # never longer than the grid's optimum (plus its resolution), never "better" than it
    assert np.hypot(*t) <= best + 0.011
    assert np.hypot(*t) >= best - 0.011 - 2 * np.pi * best / 720


def test_nothing_in_the_way_does_not_move():
    slots = pyramid(5)
    far = slots.max(axis=0) + 10.0
    assert clear_offset(slots, [far], R).tolist() == [0.0, 0.0]
    assert clear_offset(slots, np.zeros((0, 2)), R).tolist() == [0.0, 0.0]
    # a hull just outside the clearance of its nearest slot: no move either
    just = slots[2] + np.array([R + 1e-6, 0.0])
    assert gaps(slots, [just], 0).min() >= R
    assert clear_offset(slots, [just], R).tolist() == [0.0, 0.0]


def test_a_hull_right_on_a_slot_moves_by_exactly_the_clearance_when_room():
    slots = np.array([[0.0, 0.0]])
    t = clear_offset(slots, [[0.0, 0.0]], R)
    assert np.hypot(*t) == pytest.approx(R)
    slots = pyramid(4)
    t = clear_offset(slots, [slots[0]], R)  # the apex: nothing else near
    assert np.hypot(*t) == pytest.approx(R, abs=1e-9)
    assert gaps(slots, [slots[0]], t).min() >= R - 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_order_of_slots_and_hulls_does_not_matter(seed):
    rng = np.random.default_rng(100 + seed)
    slots = pyramid(6)
    hulls = slots[rng.integers(0, 6, 3)] + rng.uniform(-1.0, 1.0, (3, 2))
    t = clear_offset(slots, hulls, R)
    for _ in range(5):
        t2 = clear_offset(slots[rng.permutation(6)], hulls[rng.permutation(3)], R)
        np.testing.assert_allclose(t2, t, atol=1e-9)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="clearance"):
        clear_offset([[0, 0]], [[0, 0]], -1.0)
    with pytest.raises(ValueError, match="finite"):
        clear_offset([[0, 0]], [[np.nan, 0]], 1.0)
