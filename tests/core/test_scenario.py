"""Scenario schema: strict, every error names its key, overrides validated the same way."""

import pytest

from shoal import scenario as S

BASE = """
name = "t"
seed = 3
[swarm]
count = 2
positions = [[0.0, 0.0, 90.0], [3.0, 1.0, 0.0]]
"""


def test_defaults_filled_and_round_trip():
    s = S.loads(BASE)
    assert s.pattern.d_e == 3.5 and s.strategy.assignment == "tolc" and s.channel.loss == 0.2
    assert S.from_dict(S.to_dict(s)) == s


@pytest.mark.parametrize("extra, key", [
    ("[pattern]\nde = 1.0\n", "pattern.de"),
    ("[pattern]\nd_e = -1.0\n", "pattern.d_e"),
    ("[pattern]\nphi_e_deg = 90.0\n", "pattern.phi_e_deg"),
    ("[strategy]\nassignment = \"greedy\"\n", "strategy.assignment"),
    ("[channel]\nloss = 1.5\n", "channel.loss"),
    ("[run]\nrtf = \"fast\"\n", "run.rtf"),
    ("[swarm.extra]\nx = 1\n", "swarm.extra"),
    ("[[obstacles]]\ncircle = { center = [0.0, 0.0], radius = 0.0 }\n", "obstacles[0].circle.radius"),
    ("[[obstacles]]\npolygon = [[0.0, 0.0], [1.0, 0.0]]\n", "obstacles[0]"),
    ("[[faults]]\nat_s = 1.0\nkind = \"kill\"\n", "faults[0]"),
    ("[[faults]]\nat_s = 1.0\nkind = \"explode\"\n", "faults[0].kind"),
])
def test_errors_name_the_key(extra, key):
    with pytest.raises(S.ScenarioError) as e:
        S.loads(BASE + extra)
    assert e.value.key == key
    assert key in str(e.value)


def test_unknown_top_level_key():
    with pytest.raises(S.ScenarioError) as e:
        S.loads("colour = 1\n" + BASE)
    assert e.value.key == "colour"


def test_swarm_rules():
    with pytest.raises(S.ScenarioError, match="swarm"):
        S.loads(BASE.replace("count = 2", "count = 3"))
    with pytest.raises(S.ScenarioError, match="swarm"):
        S.loads('name = "x"\n[swarm]\ncount = 2\n')
    with pytest.raises(S.ScenarioError, match="swarm"):
        S.loads('name = "x"\n')
    s = S.loads('name = "x"\n[swarm]\ncount = 4\nspawn = { area = [[0.0, 0.0], [5.0, 5.0]] }\n')
    assert s.swarm.spawn.min_separation == 1.5


def test_fault_naming_a_missing_vehicle():
    with pytest.raises(S.ScenarioError, match="vehicle 9"):
        S.loads(BASE + "[[faults]]\nat_s = 1.0\nkind = \"kill\"\nvehicle = 9\n")


def test_overrides_apply_and_validate():
    s = S.loads(BASE, ["pattern.d_e=2.5", "strategy.assignment=hungarian", "run.rtf=100"])
    assert (s.pattern.d_e, s.strategy.assignment, s.run.rtf) == (2.5, "hungarian", 100.0)
    with pytest.raises(S.ScenarioError) as e:
        S.loads(BASE, ["pattern.d_e=0"])
    assert e.value.key == "pattern.d_e"
    with pytest.raises(S.ScenarioError) as e:
        S.loads(BASE, ["nosuch.key=1"])
    assert e.value.key == "nosuch"
    with pytest.raises(S.ScenarioError):
        S.loads(BASE, ["pattern"])


def test_bad_toml_is_a_scenario_error():
    with pytest.raises(S.ScenarioError, match="TOML"):
        S.loads("name = ")
