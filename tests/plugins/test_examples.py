"""The example plugins (examples/shoal-examples) through shoal: convergence over 5 seeds
in-process, determinism (same seed, same summary), the process mode giving the in-process
summary, a fault, and a sweep."""

import json
import subprocess
import sys
from argparse import Namespace

import pytest

from shoal.launch.analysis.summary import without_wall_clock
from shoal.launch.inproc import command as inproc
from shoal.launch.inputs import scenarios

SHOAL = (sys.executable, "-m", "shoal.launch.cli")
WEDGE = ('pattern.kind="wedge"',)
DISPLACEMENT = ('strategy.controller="displacement"',)


def run(tmp_path, name, sets, seed, scenario="paper-blender-6", record=False):
    s, _ = scenarios.load(scenario, list(sets), seed)
    out = tmp_path / name
    code = inproc.execute(Namespace(progress="never", no_record=not record), s, out, "ex")
    return code, json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("sets", [WEDGE, DISPLACEMENT], ids=["wedge", "displacement"])
def test_the_examples_converge_over_five_seeds(tmp_path, sets):
    for seed in range(1, 6):
        code, s = run(tmp_path, f"s{seed}", sets, seed)
        assert code == 0 and s["converged"], (seed, s["end_reason"])
        m = s["metrics"]
        if sets is WEDGE:  # the generic error: slots after a rigid fit, within 20 % of d_e
            assert m["max_rel_distance_error"] is None
            assert m["fit_slot_error_max_rel"] < 0.2, (seed, m["fit_slot_error_max_m"])
        else:  # the pyramid keeps Table 1's errors; plain consensus with +-10 % image
            # noise is coarse (seed 3: 33.6 %, the others 2-6 %; docs/plugins.md)
            assert m["max_rel_distance_error"] < 0.4, (seed, m["max_rel_distance_error"])


def test_same_seed_same_summary_and_a_fault(tmp_path):
    sets = (*WEDGE, *DISPLACEMENT)
    a = run(tmp_path, "a", sets, 3, "paper-matlab-10")
    b = run(tmp_path, "b", sets, 3, "paper-matlab-10")
    assert a[0] == b[0] == 0

    def text(s, name):  # the output folder's name (in the recorder's report) aside
        return json.dumps(without_wall_clock(s)).replace(str(tmp_path / name), "OUT")
    assert text(a[1], "a") == text(b[1], "b")
    code, s = run(tmp_path, "k", (*sets, "faults=[{at_s=60.0, kind='kill', vehicle=3}]"), 1,
                  "paper-matlab-10")
    assert code == 0 and s["converged"] and 3 not in s["members"]
    assert any(f["kind"] == "kill" for f in s["faults"])


@pytest.mark.system
def test_processes_give_the_in_process_summary(tmp_path):
    """The vehicle processes load the plugins as the in-process runner does."""
    sets = ["--set", WEDGE[0], "--set", DISPLACEMENT[0]]
    out = {}
    for mode, extra in (("inproc", ["--inproc"]), ("proc", ["--rtf", "max"])):
        r = subprocess.run([*SHOAL, "run", "paper-blender-6", "--seed", "1", "--out",
                            str(tmp_path / mode), "--progress", "never", *sets, *extra],
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        s = without_wall_clock(json.loads((tmp_path / mode / "summary.json").read_text()))
        for k in ("mode", "rtf_target"):
            s.pop(k)
        s["scenario"]["run"].pop("rtf")
        out[mode] = s
    assert out["inproc"] == out["proc"]
    assert (tmp_path / "proc" / "run.mcap").stat().st_size > 0
    assert (tmp_path / "proc" / "trajectories.png").stat().st_size > 0


def test_a_sweep_of_plugins(tmp_path):
    r = subprocess.run([*SHOAL, "sweep", "paper-blender-6", "--out", str(tmp_path / "sw"),
                        "--seeds", "1", "--inproc", "--no-record", "--set", WEDGE[0],
                        "--controller", "displacement,shoal_examples.displacement:Displacement"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = (tmp_path / "sw" / "results.csv").read_text().splitlines()
    assert len(rows) == 3 and "shoal_examples.displacement-Displacement" in rows[2]
