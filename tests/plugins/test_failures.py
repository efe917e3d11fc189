"""A plugin that raises, returns NaN or a non-permutation is caught: the vehicle does not
die, it reports phase "failed", and the run ends with a failure naming it (summary
``failure``, exit 1) long before max_sim_s.  In-process runs (the same vehicle code runs in
the agent process)."""

import json
import re
from argparse import Namespace

import pytest

from shoal.launch.inproc import command as inproc
from shoal.launch.inputs import scenarios

SCENARIO = "paper-blender-6"


def run(tmp_path, *sets):
    s, _ = scenarios.load(SCENARIO, list(sets), 1)
    out = tmp_path / "run"
    code = inproc.execute(Namespace(progress="never", no_record=True), s, out, "plg")
    return code, json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize(("key", "plugin", "who", "problem"), [
    ("strategy.controller", "Raises", "vehicle 2", "raised RuntimeError: boom in decide"),
    ("strategy.controller", "NanStep", "vehicle 2", "non-finite value: step [nan, 0.0]"),
    ("strategy.controller", "NanMove", "vehicle 2", "yielded Move(nan, 0.0)"),
    # every member plans: whichever agrees first reports the failure
    ("strategy.assignment", "NotPermutation", r"vehicle \d", "not a permutation of 0..5"),
    ("strategy.assignment", "AssignRaises", r"vehicle \d", "ZeroDivisionError"),
    ("pattern.kind", "TooFewSlots", r"vehicle \d", "slots(6) returned 5 slots"),
])
def test_a_broken_plugin_is_a_named_failure(tmp_path, faulty, key, plugin, who, problem):
    code, s = run(tmp_path, f'{key}="shoal_faulty:{plugin}"')
    assert code == 1 and not s["converged"] and s["end_reason"] == "failure"
    assert re.match(f"{who}: failed: {key} = 'shoal_faulty:{plugin}'", s["failure"])
    assert problem in s["failure"]
    assert s["t_end_s"] < 200.0  # ended on the failure, not at max_sim_s (1800 s)
    bad = next(v for v in s["vehicles"] if f"vehicle {v['id']}:" in s["failure"])
    assert bad["phase"] == "failed" and bad["counters"].get("plugin_errors", 0) >= 1
    if key == "strategy.controller":  # only vehicle 2 misbehaves: the others carry on
        assert all(v["phase"] != "failed" for v in s["vehicles"] if v["id"] != 2)


@pytest.mark.system
def test_with_processes_too(tmp_path, faulty):
    """The agent process loads the plugin (PYTHONPATH) and reports its failure; the
    launcher ends the run on it (processes/launch.py) with the same failure."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "shoal.launch.cli", "run", SCENARIO, "--rtf",
                        "max", "--seed", "1", "--progress", "never", "--out",
                        str(tmp_path / "p"), "--set",
                        'strategy.controller="shoal_faulty:Raises"'],
                       capture_output=True, text=True, timeout=600)
    s = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert r.returncode == 1 and s["end_reason"] == "failure"
    assert s["failure"].startswith("vehicle 2: failed: strategy.controller")
    assert "boom in decide" in r.stderr and s["t_end_s"] < 200.0
