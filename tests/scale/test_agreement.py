"""In-process and multi-process runs of the same scenario agree (a real ``shoal run``)."""

import json
import math
import subprocess
import sys

import pytest

SHOAL = (sys.executable, "-m", "shoal.launch.cli")


def keyset(d: dict, prefix="") -> set[str]:
    out = set()
    for k, v in d.items():
        out.add(prefix + k)
        if isinstance(v, dict) and k not in ("scenario", "messages", "counters", "packets_dropped",
                                              "time_per_phase_s", "drops", "camera", "world",
                                              "bus_raw", "vehicle_excess"):
            out |= keyset(v, prefix + k + ".")
    return out


@pytest.mark.system
def test_inproc_and_processes_agree_on_paper_blender_6(tmp_path):
    runs = {}
    for mode, extra in (("processes", ()), ("inproc", ("--inproc",))):
        out = tmp_path / mode
        r = subprocess.run([*SHOAL, "run", "paper-blender-6", "--out", str(out), "--progress",
                            "never", *extra], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        runs[mode] = json.loads((out / "summary.json").read_text())
    mp, ip = runs["processes"], runs["inproc"]
    assert (mp["mode"], ip["mode"]) == ("processes", "inproc")
    # the same contract: same keys at every level that is not a free-form counter map
    assert keyset(mp) == keyset(ip)
    assert {k for v in mp["vehicles"] for k in v} == {k for v in ip["vehicles"] for k in v}
    # statistically the same run: both converge with every vehicle, same slots held,
    # errors within the paper's bounds' order, times between t_lb and max_sim_s
    for s in (mp, ip):
        assert s["converged"] and s["members"] == [1, 2, 3, 4, 5, 6]
        assert s["metrics"]["max_rel_distance_error"] < 0.5
        assert s["metrics"]["max_rel_angle_error"] < 0.8
        assert s["t_lb_s"] <= s["t_cvg_s"] <= s["scenario"]["run"]["max_sim_s"]
        assert s["safety"]["ok"] and s["accounting"]["ok"]
        tr = s["traffic"]
        assert tr["packets_sent"] == tr["packets_delivered"] + sum(tr["packets_dropped"].values())
    assert mp["t_lb_s"] == ip["t_lb_s"]  # same spawn, same bound
    assert [v["start"] for v in mp["vehicles"]] == [v["start"] for v in ip["vehicles"]]
    # the plans come from noisy scans (different draws in time), yet the pyramids coincide:
    # every slot of one run has a slot of the other within d_e / 4 (neighbouring slots are
    # d_e apart, so no other arrangement passes; a CI run saw 0.5005 m with d_e = 3.5 m:
    # each pyramid is anchored on least-squares positions from +-10 % range noise)
    d_e = mp["scenario"]["pattern"]["d_e"]
    for v in ip["vehicles"]:
        assert min(math.dist(v["slot"], w["slot"]) for w in mp["vehicles"]) < d_e / 4
    # wall-clock figures differ in kind: the in-process run is not paced
    assert ip["rtf_achieved"] > mp["rtf_target"] * 0.9 or ip["wall_s"] < mp["wall_s"]
