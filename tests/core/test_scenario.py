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


# ------------------------------------------------------------------ profiles (#15)
SWITCHES = ("beta", "hampered", "loop_scan", "step", "stop_rule", "settle", "outliers",
            "scan_motion", "rocks", "consensus_stop", "share_pace", "commit", "hb_content",
            "hb_tab", "settle_wait", "early_abandon", "transit", "routes",
            "crossing", "blocked_slot", "unreachable")


def test_the_shoal_profile_is_the_schema_defaults():
    """Leaving the profile out, or naming "shoal", changes nothing: its table is the
    schema's defaults, switch by switch (so today's scenarios keep their results)."""
    plain, named = S.loads(BASE), S.loads(BASE, ['strategy.profile="shoal"'])
    assert plain == named and plain.strategy.profile == "shoal"
    assert S.Strategy() == plain.strategy and S.Noise() == plain.noise
    for section, table in S.PROFILES["shoal"].items():
        for key, value in table.items():
            assert getattr(getattr(S.Scenario(name="x", swarm=plain.swarm), section), key) == value


def test_the_paper_profile_sets_every_switch_and_explicit_keys_win():
    s = S.loads(BASE, ["strategy.profile=paper"])
    assert {k: getattr(s.strategy, k) for k in SWITCHES} == {
        k: v for k, v in S.PROFILES["paper"]["strategy"].items()}
    assert s.noise.move == "paper" and s.strategy.settle == "none" and s.strategy.beta == "paper"
    # every switch, one at a time, set on top of the profile: that one differs, no other
    shoal = S.PROFILES["shoal"]["strategy"]
    for key in SWITCHES:
        if shoal[key] == S.PROFILES["paper"]["strategy"][key]:
            continue
        t = S.loads(BASE, ["strategy.profile=paper", f"strategy.{key}={shoal[key]}"])
        assert getattr(t.strategy, key) == shoal[key]
        assert [k for k in SWITCHES if getattr(t.strategy, k) != getattr(s.strategy, k)] == [key]
    t = S.loads(BASE + '[noise]\nmove = "relative"\n', ["strategy.profile=paper"])
    assert t.noise.move == "relative" and t.strategy.settle == "none"


def test_a_resolved_scenario_reads_back_the_same_whatever_its_profile():
    """scenario.json (to_dict) holds the profile and every resolved switch: read back it is
    the same scenario, and re-resolving it is a no-op (processes read that file)."""
    for prof in ("paper", "shoal"):
        s = S.loads(BASE, [f"strategy.profile={prof}", "strategy.beta=cosine"])
        d = S.to_dict(s)
        assert d["strategy"]["profile"] == prof and all(k in d["strategy"] for k in SWITCHES)
        assert S.from_dict(d) == s and S.resolve_profile(d) == d


@pytest.mark.parametrize("bad", ['"matlab"', "3"])
def test_an_unknown_profile_names_the_key_and_lists_the_profiles(bad):
    with pytest.raises(S.ScenarioError) as e:
        S.loads(BASE, [f"strategy.profile={bad}"])
    assert e.value.key == "strategy.profile"
    assert "paper" in str(e.value) and "shoal" in str(e.value)
