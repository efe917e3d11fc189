"""Shipped scenarios validate and satisfy Assumption 1; bad scenarios exit 2 naming the key."""

import json
import subprocess
import sys

import numpy as np
import pytest

from shoal import scenario as sc
from shoal import spawn
from shoal.launch.inputs import scenarios

SHOAL = (sys.executable, "-m", "shoal.launch.cli")

NAMES = scenarios.shipped_names()
REQUIRED = {"paper-matlab-10", "paper-blender-6", "open-water-10", "reef-10", "swarm-21",
            "swarm-55"}


def run_cli(*argv, timeout=60):
    return subprocess.run([*SHOAL, *argv], capture_output=True, text=True, timeout=timeout)


def test_required_scenarios_are_shipped():
    assert REQUIRED <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_shipped_scenario_validates_and_satisfies_assumption_1(name):
    s, source = scenarios.load(name)
    assert source == f"shipped:{name}"
    assert s.name == name
    poses = spawn.initial_poses(s)
    assert [p.id for p in poses] == list(range(1, s.swarm.count + 1))
    comps = spawn.components([p.id for p in poses], spawn.camera_graph(poses, s))
    assert len(comps) == 1


def test_paper_scenarios_match_the_paper():
    m = scenarios.load("paper-matlab-10")[0]
    assert (m.swarm.count, m.pattern.d_e, m.pattern.phi_e_deg) == (10, 2.5, 20.0)
    assert m.obstacles and m.noise.img_frac == 0.1 and m.noise.move_frac == 0.1
    b = scenarios.load("paper-blender-6")[0]
    assert (b.swarm.count, b.pattern.d_e, b.pattern.phi_e_deg) == (6, 3.5, 30.0)
    assert b.swarm.positions is not None
    assert scenarios.load("swarm-21")[0].swarm.count == 21
    assert scenarios.load("swarm-55")[0].swarm.count == 55


def test_blender_vehicles_1_and_5_are_hampered_at_the_start():
    """The straight TOLC legs of vehicles 1 and 5 (and only theirs) run into a rock."""
    from shoal import assign, obstacles, pattern

    s = scenarios.load("paper-blender-6")[0]
    poses = spawn.initial_poses(s)
    ids = [p.id for p in poses]
    pts = np.array([[p.x, p.y] for p in poses])
    plan = assign.plan(ids, pts, pattern.make_pattern("pyramid", 3.5, 30.0), s.strategy.assignment)
    goals = np.array([plan.slot_of(i) for i in ids])
    blocked = obstacles.segments_blocked(pts, goals, s.obstacles)
    assert [i for i, b in zip(ids, blocked, strict=True) if b] == [1, 5]


def test_overrides_seed_rtf_and_resolved_roundtrip(tmp_path):
    s, _ = scenarios.load("open-water-10", ["pattern.d_e=3.0", "channel.loss=0.3"], seed=9,
                          rtf=50)
    assert (s.pattern.d_e, s.channel.loss, s.seed, s.run.rtf) == (3.0, 0.3, 9, 50.0)
    path = scenarios.write_resolved(tmp_path, s)
    assert scenarios.read_resolved(path) == s
    # the resolved JSON is itself a valid SCENARIO argument
    assert scenarios.load(str(path))[0] == s
    assert json.loads(path.read_text())["pattern"]["d_e"] == 3.0


def test_unknown_name_lists_shipped(tmp_path):
    with pytest.raises(sc.ScenarioError) as e:
        scenarios.load("no-such-scenario")
    assert "paper-blender-6" in str(e.value)


def test_typo_key_exits_2_naming_the_key(tmp_path):
    text = scenarios.shipped_text("paper-blender-6").replace("phi_e_deg", "phi_e_dge")
    f = tmp_path / "typo.toml"
    f.write_text(text)
    r = run_cli("run", str(f), "--dry-run")
    assert r.returncode == 2
    assert "pattern.phi_e_dge" in r.stderr and "unknown key" in r.stderr
    assert r.stdout == ""


def test_impossible_value_exits_2_naming_the_key(tmp_path):
    r = run_cli("run", "paper-blender-6", "--set", "pattern.phi_e_deg=95", "--dry-run")
    assert r.returncode == 2
    assert "pattern.phi_e_deg" in r.stderr
    f = tmp_path / "neg.toml"
    f.write_text(scenarios.shipped_text("open-water-10").replace("d_e = 3.5", "d_e = -1.0"))
    r = run_cli("run", str(f))
    assert r.returncode == 2 and "pattern.d_e" in r.stderr
    assert not (tmp_path / "runs").exists()


def test_assumption_1_violation_exits_2(tmp_path):
    f = tmp_path / "apart.toml"
    f.write_text('name = "apart"\n[swarm]\ncount = 2\npositions = [[0.0, 0.0, 0.0], '
                 '[50.0, 0.0, 0.0]]\n')
    r = run_cli("run", str(f), "--dry-run")
    assert r.returncode == 2
    assert "Assumption 1" in r.stderr


def test_unreadable_file_exits_2(tmp_path):
    r = run_cli("run", str(tmp_path / "missing.toml"), "--dry-run")
    assert r.returncode == 2 and "cannot read" in r.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed\n")
    r = run_cli("run", str(bad), "--dry-run")
    assert r.returncode == 2 and "TOML" in r.stderr


def test_unknown_channel_preset_or_mac_exits_2_listing_the_choices():
    r = run_cli("run", "paper-blender-6", "--set", "channel.preset=whoi", "--dry-run")
    assert r.returncode == 2
    assert "channel.preset" in r.stderr and "micromodem-psk1" in r.stderr and "m64" in r.stderr
    r = run_cli("run", "paper-blender-6", "--set", "channel.mac=token-ring", "--dry-run")
    assert r.returncode == 2
    assert "channel.mac" in r.stderr and all(m in r.stderr for m in ("aloha", "csma", "tdma"))


def test_tdma_slot_shorter_than_one_airtime_exits_2_naming_the_key():
    r = run_cli("run", "paper-blender-6", "--set", "channel.tdma_slot_s=0.5", "--dry-run")
    assert r.returncode == 2 and "channel.tdma_slot_s" in r.stderr and "airtime" in r.stderr
    r = run_cli("run", "paper-blender-6", "--set", "channel.tdma_slot_s=1.2", "--dry-run")
    assert r.returncode == 0, r.stderr


def test_a_preset_fills_only_the_keys_not_given():
    from shoal import scenario as sc

    s, _ = scenarios.load("paper-blender-6", ["channel.preset=m64"])
    assert (s.channel.bitrate_bps, s.channel.max_packet_bytes, s.channel.range_m) == \
        (64.0, 64, 200.0)
    s, _ = scenarios.load("paper-blender-6", ["channel.preset=nanomodem", "channel.loss=0.05"])
    assert (s.channel.bitrate_bps, s.channel.range_m, s.channel.loss) == (640.0, 2000.0, 0.05)
    for name, values in sc.PRESETS.items():
        s, _ = scenarios.load("paper-blender-6", [f"channel.preset={name}"])
        assert {k: getattr(s.channel, k) for k in values} == values
    assert sc.PRESETS["default"] == {k: getattr(sc.Channel(), k) for k in sc.PRESETS["default"]}
