"""Legs around known rocks (shoal.vehicle.routes): clearance, straight when clear, order
and rigid-motion invariance, no longer than the search bound."""

import math

import numpy as np
import pytest

from shoal.vehicle import routes


def reef(seed, n=40, box=8.0):
    rng = np.random.default_rng(seed)
    return rng, rng.uniform(-box, box, (n, 2))


def sampled_gap(start, way, pts, step=0.02):
    path = np.vstack([start, way])
    gaps = []
    for a, b in zip(path[:-1], path[1:], strict=True):
        t = np.linspace(0, 1, max(2, int(np.hypot(*(b - a)) / step)))[:, None]
        q = a + t * (b - a)
        gaps.append(np.hypot(*(q[:, None] - pts[None]).transpose(2, 0, 1)).min())
    return min(gaps)


@pytest.mark.parametrize("seed", range(4))
def test_every_route_keeps_its_clearance_sampled(seed):
    _, pts = reef(seed)
    a, b, c = np.array([-10.0, -9.0]), np.array([10.0, 9.5]), 0.8
    kept = routes.relevant(pts, a, b, c)
    way = routes.route(a, b, pts, c)
    assert np.allclose(way[-1], b)
    if len(way) > 1:
        assert sampled_gap(a, way, kept) >= c - 1e-6
        length = sum(math.dist(u, v) for u, v in zip([tuple(a)] + way[:-1], way, strict=True))
        assert length <= routes.DETOUR_FACTOR * math.dist(a, b) + 1e-9


def test_some_routes_turn_and_a_clear_leg_is_straight():
    turned = sum(len(routes.route((-10, -9), (10, 9.5), reef(s)[1], 0.8)) > 1 for s in range(4))
    assert turned >= 2
    assert routes.route((0, 0), (10, 0), [(5, 3.0), (2, -2.0)], 1.0) == [(10.0, 0.0)]
    assert routes.route((0, 0), (10, 0), [], 1.0) == [(10.0, 0.0)]


def test_one_rock_across_the_leg_is_passed_on_one_side_at_the_clearance():
    way = routes.route((0.0, 0.0), (10.0, 0.0), [(5.0, 0.0)], 1.0)
    assert len(way) == 2
    assert sampled_gap(np.zeros(2), way, np.array([[5.0, 0.0]])) >= 1.0 - 1e-9
    # within the octagon's slack of the circle's shortest way round
    # two tangents of a radius-1 disk 5 m from both ends, and the arc between them
    best = 2 * math.sqrt(25 - 1) + (math.pi - 2 * math.acos(1 / 5))
    length = sum(math.dist(u, v) for u, v in zip([(0, 0)] + way[:-1], way, strict=True))
    assert best - 1e-9 <= length <= best + 0.2


@pytest.mark.parametrize("seed", range(2))
def test_the_route_does_not_depend_on_the_points_order_and_moves_with_a_translation(seed):
    rng, pts = reef(seed)
    a, b = np.array([-10.0, -9.0]), np.array([10.0, 9.5])
    way = routes.route(a, b, pts, 0.8)
    assert routes.route(a, b, pts[rng.permutation(len(pts))], 0.8) == way
    t = np.array([3.25, -1.5])
    moved = routes.route(a + t, b + t, pts + t, 0.8)
    assert np.allclose(np.array(moved) - t, way, atol=1e-6)


def test_rocks_by_the_start_or_holding_the_goal_are_left_to_the_reactive_rules():
    # a rock 1.5 m ahead of the start (the paper's Fig. 8): straight
    assert routes.route((0, 0), (10, 0), [(1.5, 0.0), (1.9, 0.3)], 0.8) == [(10.0, 0.0)]
    # a rock at the goal: straight too
    assert routes.route((0, 0), (10, 0), [(9.8, 0.2)], 0.8) == [(10.0, 0.0)]
