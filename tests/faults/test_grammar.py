"""The --fault grammar: every documented example parses to the scenario's Fault; bad specs
are refused with a message naming the problem; shoal run exits 2 and starts nothing."""

import subprocess

import pytest

from shoal import scenario as sc
from shoal.launch.inputs import faults

from .conftest import SHOAL, small, write_small

EXAMPLES = {
    "kill:3@60": dict(kind="kill", vehicle=3, at_s=60.0),
    "restart:3@120": dict(kind="restart", vehicle=3, at_s=120.0),
    "pause:2:30@40": dict(kind="pause", vehicle=2, duration_s=30.0, at_s=40.0),
    "partition:1,2,3|4,5,6:60@50": dict(kind="partition", groups=((1, 2, 3), (4, 5, 6)),
                                        duration_s=60.0, at_s=50.0),
    "partition-oneway:1|2,3:60@50": dict(kind="partition", groups=((1,), (2, 3)),
                                         one_way=True, duration_s=60.0, at_s=50.0),
    "loss:0.6:30@40": dict(kind="loss", value=0.6, duration_s=30.0, at_s=40.0),
    "delay:2.0:30@40": dict(kind="delay", value=2.0, duration_s=30.0, at_s=40.0),
    "duplicate:0.3:30@40": dict(kind="duplicate", value=0.3, duration_s=30.0, at_s=40.0),
    "reorder:0.3:30@40": dict(kind="reorder", value=0.3, duration_s=30.0, at_s=40.0),
    "swizzle:60@40": dict(kind="swizzle", duration_s=60.0, at_s=40.0),
    "swizzle:60:4@40": dict(kind="swizzle", duration_s=60.0, value=4.0, at_s=40.0),
    "blackout:4:20@30": dict(kind="blackout", vehicle=4, duration_s=20.0, at_s=30.0),
    "misread:4:0.3@30": dict(kind="misread", vehicle=4, value=0.3, at_s=30.0),
    "misread:4:0.3:10@30": dict(kind="misread", vehicle=4, value=0.3, duration_s=10.0,
                                at_s=30.0),
    "compass-bias:2:15@30": dict(kind="compass-bias", vehicle=2, value=15.0, at_s=30.0),
    "compass-bias:2:-7.5@30.5s": dict(kind="compass-bias", vehicle=2, value=-7.5, at_s=30.5),
}


@pytest.mark.parametrize("spec", sorted(EXAMPLES))
def test_documented_examples_parse_to_the_scenario_fault(spec):
    assert faults.parse(spec, count=6) == sc.Fault(**EXAMPLES[spec])


@pytest.mark.parametrize("spec, problem", [
    ("kill:3", "KIND:ARGS@TIME"),
    ("@30", "KIND:ARGS@TIME"),
    ("explode:3@30", "unknown kind 'explode'"),
    ("kill:9@30", "vehicle 9 is not in 1..6"),
    ("kill:0@30", "vehicle 0 is not in 1..6"),
    ("kill:x@30", "vehicle 'x' is not an id"),
    ("kill:3:4@30", "kill takes kill:V@TIME"),
    ("pause:2@30", "pause takes pause:V:DUR@TIME"),
    ("pause:2:-1@30", "duration must be > 0"),
    ("pause:2:0@30", "duration must be > 0"),
    ("loss:1.5:30@40", "probability 1.5 is not in [0, 1]"),
    ("loss:nan:30@40", "is not a number"),
    ("delay:-2:30@40", "delay must be >= 0"),
    ("kill:3@-5", "time must be >= 0"),
    ("kill:3@soon", "time 'soon' is not a number"),
    ("partition:1,2:30@5", "two or more non-empty groups"),
    ("partition:1,2|2,3:30@5", "in two partition groups"),
    ("partition:1,2||3:30@5", "two or more non-empty groups"),
    ("swizzle:30:9@5", "swizzle count 9 is not in 1..6"),
    ("swizzle:30:1.5@5", "swizzle count 1.5"),
    ("compass-bias:2:400@5", "compass bias 400"),
    ("world-restart@30", "world-restart is not supported"),
])
def test_bad_specs_name_the_problem(spec, problem):
    with pytest.raises(faults.FaultSpecError) as e:
        faults.parse(spec, count=6)
    assert problem in str(e.value) and repr(spec) in str(e.value)


def test_cli_faults_are_appended_to_the_scenario_and_settle_time_is_the_last_heal():
    s = small(1, ["kill:3@60", "loss:0.5:30@40"])
    assert [f.kind for f in s.faults] == ["kill", "loss"]
    assert faults.settle_time(s) == 70.0
    steps = faults.process_steps(small(1, ["pause:2:30@40", "kill:3@10", "restart:3@40"]))
    assert [(x.at, x.action, x.vehicle) for x in steps] == [
        (10.0, "kill", 3), (40.0, "restart", 3), (40.0, "stop", 2), (70.0, "cont", 2)]


def test_shoal_run_refuses_a_bad_fault_with_exit_2_and_writes_nothing(tmp_path):
    out = tmp_path / "never"
    for spec, problem in (("kill:7@10", "vehicle 7 is not in 1..5"),
                          ("world-restart@3", "not supported")):
        r = subprocess.run([*SHOAL, "run", str(write_small(tmp_path, 1)), "--out", str(out),
                            "--fault", spec], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r.stderr
        assert problem in r.stderr
        assert not out.exists()


def test_dry_run_lists_each_fault_with_who_applies_it(tmp_path):
    r = subprocess.run([*SHOAL, "run", str(write_small(tmp_path, 1)), "--dry-run",
                        "--fault", "kill:3@60", "--fault", "partition:1,2|3,4,5:20@30"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    lines = [x for x in r.stdout.splitlines() if x.startswith("fault")]
    assert lines[0].startswith("fault (world): t=30 s partition")
    assert lines[1].startswith("fault (launcher): t=60 s kill vehicle=3")
