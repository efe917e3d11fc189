"""Loading plugins (shoal.plugins): names, entry points, import paths, and the exit 2 of a
bad one naming the key and the problem."""

import json
import subprocess
import sys

import numpy as np
import pytest

from shoal import assign, plugins
from shoal import scenario as sc
from shoal.pattern import make_pattern

BASE = 'name = "t"\n[swarm]\ncount = 4\npositions = [[0,0,0],[2,0,0],[0,2,0],[2,2,0]]\n'
SHOAL = (sys.executable, "-m", "shoal.launch.cli")


def load(*sets):
    return sc.loads(BASE, list(sets))


@pytest.mark.parametrize(("key", "value", "problem"), [
    ("pattern.kind", "nosuch:Thing", "cannot import 'nosuch': ModuleNotFoundError"),
    ("pattern.kind", "wedgie", "unknown name 'wedgie'"),
    ("pattern.kind", "math:nosuch", "has no attribute 'nosuch'"),
    ("pattern.kind", "math:pi", "not a factory"),
    ("strategy.controller", "flock", "not an entry point of 'shoal.controllers'"),
    ("strategy.assignment", "fractions:Fraction", "failed to construct"),
])
def test_a_bad_name_is_a_scenario_error_naming_the_key(key, value, problem):
    with pytest.raises(sc.ScenarioError) as e:
        load(f'{key}="{value}"')
    assert e.value.key == key and problem in e.value.problem


def test_an_object_without_the_interface_is_refused(faulty):
    with pytest.raises(sc.ScenarioError) as e:
        load('pattern.kind="shoal_faulty:NoSlots"')
    assert e.value.key == "pattern.kind" and "without slots()" in e.value.problem
    with pytest.raises(sc.ScenarioError) as e:  # a pattern is not an assigner
        load('strategy.assignment="shoal_faulty:TooFewSlots"')
    assert e.value.key == "strategy.assignment" and "without assign()" in e.value.problem


def test_shoal_run_exits_2_naming_the_key_and_the_import_error(tmp_path):
    r = subprocess.run([*SHOAL, "run", "paper-blender-6", "--inproc", "--out", str(tmp_path),
                        "--set", 'pattern.kind="nosuch:Thing"'], capture_output=True, text=True)
    assert r.returncode == 2
    assert "pattern.kind" in r.stderr and "No module named 'nosuch'" in r.stderr


def test_the_agent_process_loads_the_same_way(tmp_path):
    """A vehicle process given a scenario naming a missing plugin exits 2 naming it."""
    s = sc.to_dict(load())
    s["strategy"]["controller"] = "nosuch.ctl:Flock"
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(s))
    r = subprocess.run([*SHOAL, "agent", "--id", "1", "--scenario", str(path), "--run", "r",
                        "--connect", "tcp/127.0.0.1:1"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "strategy.controller" in r.stderr and "nosuch" in r.stderr


def test_entry_point_names_and_import_paths_give_the_same_plugin():
    a, b = load('pattern.kind="wedge"'), load('pattern.kind="shoal_examples.wedge:Wedge"')
    pa, pb = plugins.resolve(a).pattern, plugins.resolve(b).pattern
    for n in (1, 2, 7):
        assert np.array_equal(pa.slots(n).xy, pb.slots(n).xy)
        assert pa.slots(n).parent == pb.slots(n).parent
    c = plugins.resolve(load('strategy.controller="displacement"')).controller
    assert type(c.inner).__name__ == "Displacement"


def test_builtins_resolve_to_todays_code():
    r = plugins.resolve(load())
    assert r.pattern == make_pattern("pyramid", 3.5, 30.0)
    assert r.assigner == assign.BuiltinAssigner("tolc")
    assert type(r.controller).__name__ == "Hybrid"


def test_a_plugin_assigner_matches_a_brute_force_oracle(faulty):
    """The plugin path of assign.plan: the brute-force min-total plugin gives hungarian's
    total on small random cases (several seeds), and its plan is a permutation."""
    s = load('strategy.assignment="shoal_faulty:BruteForce"')
    brute = plugins.resolve(s).assigner
    pat = make_pattern("pyramid", 3.5, 30.0)
    for seed in range(6):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(2, 7))
        pts = rng.uniform(-10, 10, (n, 2))
        ids = [int(i) for i in rng.permutation(np.arange(1, n + 1))]
        got = assign.plan(ids, pts, pat, brute)
        ref = assign.plan(ids, pts, pat, "hungarian")
        assert got.total == pytest.approx(ref.total, abs=1e-6)
        assert sorted(got.ord_of.values()) == list(range(n))
        assert got.method == "shoal_faulty:BruteForce"


def test_broken_answers_raise_plugin_errors_naming_the_key(faulty):
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    bad = plugins.resolve(load('strategy.assignment="shoal_faulty:NotPermutation"')).assigner
    with pytest.raises(plugins.PluginError, match="strategy.assignment.*not a permutation"):
        assign.plan([1, 2, 3], pts, make_pattern("pyramid", 3.5, 30.0), bad)
    raising = plugins.resolve(load('strategy.assignment="shoal_faulty:AssignRaises"')).assigner
    with pytest.raises(plugins.PluginError, match="ZeroDivisionError: assigner failed"):
        assign.plan([1, 2, 3], pts, make_pattern("pyramid", 3.5, 30.0), raising)
    few = plugins.resolve(load('pattern.kind="shoal_faulty:TooFewSlots"')).pattern
    with pytest.raises(plugins.PluginError, match="pattern.kind.*slots\\(3\\) returned 2"):
        few.slots(3)


@pytest.mark.parametrize(("perm", "ok"), [
    ([2, 0, 1], True), (np.array([1.0, 0.0, 2.0]), True), ([0, 0, 1], False),
    ([0, 1], False), ([0.5, 1, 2], False), ([np.nan, 1, 2], False), ("012", False),
    ([0, 1, 3], False),
])
def test_check_permutation(perm, ok):
    if ok:
        assert sorted(plugins.check_permutation(perm, 3).tolist()) == [0, 1, 2]
    else:
        with pytest.raises(plugins.PluginError):
            plugins.check_permutation(perm, 3)
