"""Profiles and the fair consensus baseline in full in-process runs (#15; docs/results.md).

* The consensus baseline's formation-wide stop (``strategy.consensus_stop = "formation"``):
  over seeds where the early stop leaves a vehicle behind, every pair ends within the
  paper's consensus bounds, a vehicle that loops again arrives anew and t_cvg is the last
  arrival; ``"early"`` is today's variant, unchanged.
* ``strategy.profile = "paper"``: the run's scenario.json shows the profile and every
  switch at the paper's reading; the same seed under the default profile is today's run.
"""

import json
from argparse import Namespace

import pytest

from shoal import scenario as sc
from shoal.launch.inproc import command as inproc_cmd
from shoal.launch.inputs import scenarios

PAPER_CONSENSUS = (0.4004, 0.4696)  # the paper's Table 1 consensus maxima (distance, angle)


def run(tmp_path, name, seed, *sets):
    s, _ = scenarios.load("paper-blender-6", list(sets), seed)
    out = tmp_path / name
    code = inproc_cmd.execute(Namespace(progress="never", no_record=True), s, out, name)
    return code, json.loads((out / "summary.json").read_text()), out


@pytest.mark.parametrize("seed", [9, 12])
def test_the_formation_stop_leaves_nobody_behind(tmp_path, seed):
    """Seeds 9 and 12 are Table 1's worst early stops (157 % at seed 12, the root left
    4 m short at seed 9): with the formation-wide stop every pair is within the paper's
    consensus bounds, and t_cvg is the last vehicle's (last) arrival."""
    # the seeds were found on the per-link channel, planning after the digest agreement,
    # before a blocked slot was re-planned (#14: with "replan" the early stop's root, left
    # short by a slot it took for blocked, asks for a new epoch and the early run is fine)
    found = ("channel.collisions=none", "strategy.commit=agreed", "strategy.blocked_slot=stay")
    _, early, _ = run(tmp_path, "early", seed, "strategy.controller=consensus",
                      "strategy.consensus_stop=early", *found)
    code, fair, _ = run(tmp_path, "fair", seed, "strategy.controller=consensus", *found)
    assert early["metrics"]["max_rel_distance_error"] > PAPER_CONSENSUS[0]
    assert code == 0 and fair["converged"]
    m = fair["metrics"]
    assert m["max_rel_distance_error"] <= PAPER_CONSENSUS[0]
    assert m["max_rel_angle_error"] <= PAPER_CONSENSUS[1]
    assert fair["t_cvg_s"] == max(v["arrived_t_s"] for v in fair["vehicles"])
    # someone looped again after its first stop, so it arrived later than the early run
    assert sum(v["loops"] for v in fair["vehicles"]) > sum(v["loops"] for v in early["vehicles"])


def test_the_paper_profile_is_written_out_resolved(tmp_path):
    code, s, out = run(tmp_path, "paper", 1, "strategy.profile=paper")
    written = json.loads((out / "scenario.json").read_text())
    assert written["strategy"]["profile"] == "paper"
    for section, table in sc.PROFILES["paper"].items():
        for key, value in table.items():
            assert written[section][key] == value == s["scenario"][section][key]
    assert code in (0, 3)  # converged or not: the paper's reading is measured, not assumed
