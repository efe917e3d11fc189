"""shoal.spawn and shoal.obstacles: initial poses and Assumption 1 (properties, oracles)."""

import numpy as np
import pytest

from shoal import obstacles as obs
from shoal import scenario, spawn

ROCKS = """
[[obstacles]]
circle = { center = [0.0, 0.0], radius = 2.0 }
[[obstacles]]
polygon = [[4.0, 4.0], [8.0, 4.0], [8.0, 8.0], [7.0, 8.0], [7.0, 5.0], [5.0, 5.0], [5.0, 8.0], [4.0, 8.0]]
"""


def random_scenario(seed, count=20, area=10.0, sep=1.5, extra=ROCKS, range_m=7.0):
    return scenario.loads(f"""
name = "t"
seed = {seed}
[swarm]
count = {count}
spawn = {{ area = [[-{area}, -{area}], [{area}, {area}]], min_separation = {sep} }}
[camera]
range_m = {range_m}
{extra}
""")


def explicit(positions, extra=""):
    rows = ", ".join(f"[{x}, {y}, {h}]" for x, y, h in positions)
    return scenario.loads(f"""
name = "t"
[swarm]
count = {len(positions)}
positions = [{rows}]
{extra}
""")


def test_same_seed_same_poses_and_other_seed_differs():
    a = spawn.initial_poses(random_scenario(7))
    b = spawn.initial_poses(random_scenario(7))
    c = spawn.initial_poses(random_scenario(8))
    assert a == b
    assert a != c


@pytest.mark.parametrize("seed", range(6))
def test_random_spawn_respects_separation_obstacles_and_assumption_1(seed):
    s = random_scenario(seed)
    poses = spawn.initial_poses(s)
    assert [p.id for p in poses] == list(range(1, 21))
    xy = np.array([(p.x, p.y) for p in poses])
    i, j = np.triu_indices(len(xy), 1)
    assert np.linalg.norm(xy[i] - xy[j], axis=1).min() >= 1.5
    assert obs.signed_clearance(xy, s.obstacles).min() >= spawn.hull_radius(s)
    assert np.all(np.abs(xy) <= 10.0)
    assert all(0.0 <= p.heading_deg < 360.0 for p in poses)
    assert len(spawn.components([p.id for p in poses], spawn.camera_graph(poses, s))) == 1


def test_rock_between_two_groups_violates_assumption_1_and_names_components():
    positions = [(-3.0, 0.0, 0.0), (-3.0, 1.0, 0.0), (3.0, 0.0, 0.0)]
    rock = "[[obstacles]]\ncircle = { center = [0.0, 0.0], radius = 1.0 }\n"
    with pytest.raises(spawn.SpawnError, match=r"Assumption 1.*\{1, 2\}; \{3\}"):
        spawn.initial_poses(explicit(positions, rock))
    # vehicle 2 sees past the rock to 3 -> connected; without the rock -> connected
    assert len(spawn.initial_poses(explicit(positions))) == 3


def test_out_of_range_violates_assumption_1():
    with pytest.raises(spawn.SpawnError, match="Assumption 1"):
        spawn.initial_poses(explicit([(0.0, 0.0, 0.0), (7.5, 0.0, 0.0)]))
    assert len(spawn.initial_poses(explicit([(0.0, 0.0, 0.0), (6.9, 0.0, 0.0)]))) == 2


def test_random_spawn_that_cannot_connect_raises_after_resampling():
    s = random_scenario(1, count=6, area=90.0, range_m=2.0, extra="")
    with pytest.raises(spawn.SpawnError, match="Assumption 1.*random draws"):
        spawn.initial_poses(s)


def test_impossible_packing_and_bad_explicit_positions_raise():
    with pytest.raises(spawn.SpawnError, match="could not place"):
        spawn.initial_poses(random_scenario(1, count=30, area=2.0, extra=""))
    rock = "[[obstacles]]\ncircle = { center = [0.0, 0.0], radius = 1.0 }\n"
    with pytest.raises(spawn.SpawnError, match="vehicle 1 .* overlaps an obstacle"):
        spawn.initial_poses(explicit([(0.5, 0.0, 0.0), (3.0, 0.0, 0.0)], rock))
    with pytest.raises(spawn.SpawnError, match="vehicles 1 and 2 overlap"):
        spawn.initial_poses(explicit([(0.0, 0.0, 0.0), (0.3, 0.0, 0.0)]))
    with pytest.raises(spawn.SpawnError, match="outside the arena"):
        spawn.initial_poses(explicit([(0.0, 0.0, 0.0), (1.0, 150.0, 0.0)]))


def test_segments_blocked_matches_dense_sampling_oracle():
    s = random_scenario(0)
    rng = np.random.default_rng(5)
    p0 = rng.uniform(-10, 10, size=(400, 2))
    p1 = rng.uniform(-10, 10, size=(400, 2))
    got = obs.segments_blocked(p0, p1, s.obstacles)
    u = np.linspace(0.0, 1.0, 1001)   # spacing <= 2.9 cm: sampled minimum off by <= 1.5 cm
    checked = 0
    for k in range(len(p0)):
        pts = p0[k] + u[:, None] * (p1[k] - p0[k])
        c = obs.signed_clearance(pts, s.obstacles).min()
        if abs(c) < 0.02:  # grazing: the sampled oracle is not exact there
            continue
        checked += 1
        assert got[k] == (c < 0), (p0[k], p1[k], c)
    assert checked > 300 and got.any() and not got.all()


def test_signed_clearance_of_concave_polygon():
    s = random_scenario(0)
    pts = np.array([[6.0, 6.0], [4.5, 6.0], [6.0, 4.5], [10.0, 6.0]])
    c = obs.signed_clearance(pts, s.obstacles[1:])
    assert c[0] == pytest.approx(1.0)      # inside the U's notch: outside the polygon
    assert c[1] == pytest.approx(-0.5)     # in the left arm
    assert c[2] == pytest.approx(-0.5)     # in the base
    assert c[3] == pytest.approx(2.0)
