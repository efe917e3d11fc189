"""Slot errors after a rigid fit (shoal.metrics.fitted_slot_errors): the error of a
pattern that is not the pyramid."""

import math

import numpy as np
import pytest

from shoal.metrics import fitted_slot_errors


def rot(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def case(seed, n=7):
    rng = np.random.default_rng(seed)
    slots = rng.uniform(-5, 5, (n, 2))
    ords = rng.permutation(n)
    return rng, slots, {v + 1: int(o) for v, o in enumerate(ords)}


@pytest.mark.parametrize("seed", range(5))
def test_a_perfect_formation_anywhere_in_any_heading_scores_zero(seed):
    rng, slots, ord_of = case(seed)
    r, t = rot(rng.uniform(0, 360)), rng.uniform(-50, 50, 2)
    final = {v: tuple(slots[o] @ r.T + t) for v, o in ord_of.items()}
    fit = fitted_slot_errors(final, ord_of, slots)
    assert fit.max_m == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_invariant_to_rigid_motion_and_order_and_bounded_by_the_unfitted_error(seed):
    rng, slots, ord_of = case(seed)
    final = {v: tuple(slots[o] + rng.normal(0, 0.3, 2)) for v, o in ord_of.items()}
    a = fitted_slot_errors(final, ord_of, slots)
    r, t = rot(rng.uniform(0, 360)), rng.uniform(-50, 50, 2)
    moved = {v: tuple(np.asarray(p) @ r.T + t) for v, p in reversed(final.items())}
    b = fitted_slot_errors(moved, dict(reversed(ord_of.items())), slots)
    assert b.rms_m == pytest.approx(a.rms_m) and b.max_m == pytest.approx(a.max_m)
    for v in ord_of:
        assert b.per_vehicle[v] == pytest.approx(a.per_vehicle[v])
    # least squares: the fit's RMS is never above the identity placement's
    raw = np.sqrt(np.mean([np.sum((np.asarray(final[v]) - slots[o]) ** 2)
                           for v, o in ord_of.items()]))
    assert a.rms_m <= raw + 1e-12


def test_a_reflection_is_not_a_rigid_motion():
    _, slots, ord_of = case(1)
    mirror = {v: (-slots[o][0], slots[o][1]) for v, o in ord_of.items()}
    assert fitted_slot_errors(mirror, ord_of, slots).max_m > 0.1


def test_vehicles_without_an_ord_are_skipped_and_bad_input_refused():
    _, slots, ord_of = case(2)
    final = {v: tuple(slots[o]) for v, o in ord_of.items()}
    fit = fitted_slot_errors({**final, 99: (1e3, 1e3)}, {**ord_of, 99: None}, slots)
    assert fit.max_m == pytest.approx(0.0, abs=1e-9) and 99 not in fit.per_vehicle
    with pytest.raises(ValueError):
        fitted_slot_errors(final, {**ord_of, 1: ord_of[2]}, slots)
