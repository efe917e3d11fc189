"""The loop's helpers: sector headings (against brute-force covers and tours), the outlier
filter, the free goal by a rock, the running estimates."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal.vehicle.estimate import Fixes, free_goal, inliers
from shoal.vehicle.scan import SECTOR_MARGIN_DEG, sector_headings, sweep_order

HFOV = 60.0
HALF = HFOV / 2 - SECTOR_MARGIN_DEG


def ang(a, b):
    return abs((a - b + 180.0) % 360.0 - 180.0)


def min_cover(bearings, half):
    """Brute force: the fewest arcs of half-width ``half`` covering every bearing; an
    optimal cover can always put each arc's clockwise edge on a bearing."""
    cands = [(b + half) % 360.0 for b in bearings]
    for k in range(1, len(bearings) + 1):
        for sub in itertools.combinations(cands, k):
            if all(min(ang(b, c) for c in sub) <= half + 1e-9 for b in bearings):
                return k
    raise AssertionError("no cover")


def turning(order, current):
    pts = [current, *order]
    return sum(ang(a, b) for a, b in zip(pts, pts[1:], strict=False))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(0, 360, allow_nan=False), min_size=1, max_size=6),
       st.floats(0, 360, allow_nan=False))
def test_sector_headings_cover_every_bearing_with_the_fewest_frames(bearings, current):
    hs = sector_headings(bearings, HFOV, current)
    assert all(min(ang(b, h) for h in hs) <= HALF + 1e-6 for b in bearings)
    assert len(hs) == min_cover(bearings, HALF)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(0, 360, exclude_max=True), min_size=1, max_size=5, unique=True),
       st.floats(0, 360, allow_nan=False))
def test_sweep_order_turns_no_more_than_the_best_tour(heads, current):
    order = sweep_order(heads, current)
    assert sorted(order) == sorted(h % 360.0 for h in heads)
    best = min(turning(p, current) for p in itertools.permutations(heads))
    assert turning(order, current) <= best + 1e-6


def test_a_full_ring_of_bearings_needs_the_full_count():
    bearings = np.arange(0.0, 360.0, 10.0)  # 36 bearings, an arc of 40 deg holds 5
    hs = sector_headings(bearings, HFOV, 0.0)
    assert all(min(ang(b, h) for h in hs) <= HALF + 1e-6 for b in bearings)
    assert len(hs) == int(np.ceil(36 / 5))
    assert sector_headings([], HFOV, 0.0) == []


def test_inliers_drop_a_neighbour_that_is_not_where_the_plan_expects_it():
    rng = np.random.default_rng(0)
    expected = {k: tuple(rng.uniform(-6, 6, 2)) for k in range(6)}
    offset = np.array([0.4, -0.3])  # my own error: every e_ij shares it
    measured = {k: tuple(np.add(v, offset) + rng.normal(0, 0.03, 2)) for k, v in expected.items()}
    assert inliers(measured, expected, 0.3 * 3.5) == measured  # consistent: all kept
    moving = dict(measured)
    moving[3] = tuple(np.add(expected[3], offset) + (2.5, 1.0))  # still on its way
    kept = inliers(moving, expected, 0.3 * 3.5)
    assert set(kept) == set(measured) - {3}
    two = {k: moving[k] for k in (1, 3)}
    assert inliers(two, expected, 0.3 * 3.5) == two  # no majority: nothing dropped


def test_free_goal_stops_short_of_a_rock_on_the_slot():
    rock = np.array([4.0, 0.0])
    pts = rock + 0.5 * np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 40)),
                                        np.sin(np.linspace(0, 2 * np.pi, 40))])
    standoff = 0.6
    goal = free_goal(pts, rock, standoff)  # the slot is the rock's centre
    d = np.min(np.hypot(*(pts - goal).T))
    assert d >= standoff - 1e-9 and abs(goal[1]) < 1e-9  # on the way, clear of the rock
    assert goal[0] > 4.0 - 0.5 - standoff - 0.1  # as close as the standoff allows
    assert np.allclose(free_goal(pts, np.array([0.0, 3.0]), standoff), (0.0, 3.0))
    assert np.allclose(free_goal(np.zeros((0, 2)), rock, standoff), rock)


def test_fixes_average_small_moves_and_forget_after_a_far_step():
    f = Fixes()
    assert f.add(np.array([0.2, 0.0])) is None  # one estimate is no mean
    f.moved(np.array([0.1, 0.0]), keep_below=0.5)
    m = f.add(np.array([0.1, 0.0]))
    assert m == pytest.approx(0.1)
    f.moved(np.array([1.0, 0.0]), keep_below=0.5)  # far step: the old ones vouch for it
    assert f.add(np.array([0.05, 0.0])) is None
