"""Generated scenario families ([generate], shoal.generate): seeded, at the asked density,
plain in scenario.json, and a field that leaves no room exits 2 naming the key."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from shoal import obstacles as obs
from shoal import scenario as sc
from shoal import scenario_io, spawn


def raw(kind="reef", density=0.04, count=12, layout=None, **field):
    d = {"name": "g", "seed": 3, "swarm": {"count": count, "spawn": {
        "area": [[-11.0, -11.0], [11.0, 11.0]], "min_separation": 1.5}},
         "generate": {"obstacles": {"kind": kind, "density": density, **field}}}
    if layout:
        d["generate"]["spawn"] = {"layout": layout}
    return d


def circles(s):
    return np.array([(*o.circle.center, o.circle.radius) for o in s.obstacles if o.circle])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_reef_is_seeded_at_its_density_and_keeps_its_gap(seed):
    s = scenario_io.from_raw({**raw(), "seed": seed})
    assert scenario_io.from_raw({**raw(), "seed": seed}) == s  # same seed, same reef and starts
    c = circles(s)
    area = 22.0 * 22.0
    cover = float(np.sum(math.pi * c[:, 2] ** 2)) / area
    assert 0.04 <= cover <= 0.04 + math.pi * 0.8**2 / area
    i, j = np.triu_indices(len(c), 1)
    assert np.min(np.hypot(*(c[i, :2] - c[j, :2]).T) - c[i, 2] - c[j, 2]) >= 1.2 - 1e-9
    poses = spawn.initial_poses(s)  # the starts: explicit, clear of rocks, connected
    assert s.swarm.positions is not None and s.swarm.spawn is None
    assert np.all(obs.signed_clearance(np.array([[p.x, p.y] for p in poses]), s.obstacles)
                  >= spawn.hull_radius(s))
    other = scenario_io.from_raw({**raw(), "seed": seed + 10})
    assert circles(other).shape != c.shape or not np.allclose(circles(other), c)


def test_a_grid_has_the_spacing_of_its_density():
    s = scenario_io.from_raw(raw("grid", 0.03, count=20, radius=[0.3, 0.3]))
    c = circles(s)
    xs = np.unique(np.round(c[:, 0], 9))
    assert np.allclose(np.diff(xs), 0.3 * math.sqrt(math.pi / 0.03))


def test_layouts_line_and_clusters_with_a_thin_bridge():
    line = scenario_io.from_raw({**raw("reef", 0.0, count=8, layout="line"),
                         "swarm": {"count": 8, "spawn": {"area": [[-10.0, -2.0], [10.0, 2.0]]}}})
    xs = [p[0] for p in line.swarm.positions]
    assert xs == sorted(xs) and max(abs(p[1]) for p in line.swarm.positions) <= 0.5 + 1e-9
    d = {"name": "c", "seed": 4, "swarm": {"count": 23, "spawn": {
        "area": [[-19.0, -6.0], [19.0, 6.0]]}},
         "generate": {"spawn": {"layout": "clusters", "groups": 2, "bridge": 3}}}
    s = scenario_io.from_raw(d)
    poses = spawn.initial_poses(s)
    edges = spawn.camera_graph(poses, s)
    assert len(spawn.components([p.id for p in poses], edges)) == 1
    bridge = {21, 22, 23}  # the chain is drawn last; without it the groups fall apart
    rest = [(a, b) for a, b in edges if a not in bridge and b not in bridge]
    assert len(spawn.components([p.id for p in poses if p.id not in bridge], rest)) == 2


def test_scenario_json_is_plain_and_reloads_the_same(tmp_path):
    s = scenario_io.from_raw(raw())
    text = json.dumps(sc.to_dict(s))
    assert "generate" not in text
    assert sc.from_dict(json.loads(text)) == s


@pytest.mark.parametrize("bad, key", [
    ({"kind": "reef", "density": 0.5}, "generate.obstacles.density"),
    ({"kind": "grid", "density": 0.3, "radius": [0.5, 0.5]}, "generate.obstacles.density"),
    ({"kind": "reef", "colour": 1}, "generate.obstacles.colour"),
    ({"kind": "lava"}, "generate.obstacles.kind"),
])
def test_bad_generators_name_the_key(bad, key):
    with pytest.raises(sc.ScenarioError) as e:
        scenario_io.from_raw({**raw(), "generate": {"obstacles": bad}})
    assert e.value.key == key


def test_a_field_that_breaks_assumption_1_exits_2_naming_the_key(tmp_path):
    f = tmp_path / "dense.json"
    f.write_text(json.dumps(raw("reef", 0.2, count=21, gap=0.3)))
    r = subprocess.run([sys.executable, "-m", "shoal.launch.cli", "run", str(f), "--dry-run"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "generate.obstacles.density" in r.stderr
    assert "camera graph" in r.stderr or "no room" in r.stderr
