"""System tests: real router, world and vehicle processes launched by ``shoal run``."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from shoal.launch.analysis import recorder

pytestmark = pytest.mark.system
SHOAL = (sys.executable, "-m", "shoal.launch.cli")


def recompute(summary):
    """Table-1 maxima from the summary's final truth poses (independent of shoal.metrics)."""
    v = {x["id"]: x for x in summary["vehicles"]}
    a = math.radians(summary["pattern"]["axis_deg"])
    fwd = np.array([math.cos(a), math.sin(a)])
    d_e, phi_e = summary["pattern"]["d_e"], summary["pattern"]["phi_e_deg"]
    rd, rp = [], []
    for x in summary["vehicles"]:
        if x["parent_id"] is None:
            continue
        vec = np.array(v[x["parent_id"]]["final"][:2]) - np.array(x["final"][:2])
        d = float(np.linalg.norm(vec))
        rd.append(abs(d - d_e) / d_e)
        rp.append(abs(math.degrees(math.acos(np.clip(vec @ fwd / d, -1, 1))) - phi_e) / phi_e)
    return max(rd), max(rp)


def test_paper_blender_6_completes_within_the_papers_bounds(tmp_path):
    out = tmp_path / "blender"
    r = subprocess.run([*SHOAL, "run", "paper-blender-6", "--out", str(out), "--rtf", "40",
                        "--set", "run.max_sim_s=1200", "--progress", "never"],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "max |d_re - d_e| / d_e" in r.stdout  # the Table-1 table is printed
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] is True and s["t_cvg_s"] > 0 and s["t_lb_s"] > 0
    assert s["t_cvg_s"] >= s["t_lb_s"]  # the lower bound is one
    m = s["metrics"]
    assert m["max_rel_distance_error"] <= 0.25
    assert m["max_rel_angle_error"] <= 0.40
    assert [p["exit_code"] for p in s["processes"]] == [0] * (2 + 6)
    assert {p["name"] for p in s["processes"]} == {"router", "world"} | {
        f"agent-{i}" for i in range(1, 7)}
    d, p = recompute(s)
    assert m["max_rel_distance_error"] == pytest.approx(d, abs=1e-9)
    assert m["max_rel_angle_error"] == pytest.approx(p, abs=1e-9)
    assert sorted(v["ord"] for v in s["vehicles"]) == list(range(6))
    tr = s["traffic"]
    assert tr["packets_sent"] > 0
    # exact in the final report: packets still in the water at the stop are "in_flight" drops
    assert tr["packets_sent"] == tr["packets_delivered"] + sum(tr["packets_dropped"].values())
    # the recording holds every vehicle's messages and ground truth at >= 2 Hz
    topics, truth_t = {}, []
    for topic, msg, _, _ in recorder.read(out / "run.mcap"):
        topics[topic] = topics.get(topic, 0) + 1
        if topic.endswith("/world/truth"):
            truth_t.append(msg.t)
    run = s["run"]
    for i in range(1, 7):
        for kind in ("status", "cmd", "sense"):
            assert topics.get(f"shoal/{run}/agent/{i}/{kind}", 0) > 0, (i, kind)
    assert len(truth_t) >= 2 * s["t_end_s"] * 0.95
    assert (out / "trajectories.png").stat().st_size > 10_000


def _cmdline_mentions(text: str) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit() and int(d) != os.getpid():
            try:
                cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if text in cmd:
                out.append(int(d))
    return out


def test_sigint_during_a_run_leaves_no_process_behind(tmp_path, procscan):
    out = tmp_path / "interrupted"
    launcher = subprocess.Popen([*SHOAL, "run", "paper-blender-6", "--out", str(out), "--rtf",
                                 "5", "--progress", "never"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
    try:
        pids_file = out / "pids.json"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and launcher.poll() is None:
            if pids_file.exists() and "router ready" in (out / "logs" / "router.out").read_text():
                break
            time.sleep(0.1)
        time.sleep(2.0)  # well into the run
        assert launcher.poll() is None
        children = json.loads(pids_file.read_text())
        assert len(children) == 2 + 6
        launcher.send_signal(signal.SIGINT)
        stdout, stderr = launcher.communicate(timeout=60)
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait()
    assert launcher.returncode == 130, stderr
    assert "interrupted" in stderr
    for c in children:
        assert not procscan.alive(c["pid"]), c
        assert procscan.in_session(c["pid"]) == [], c
    assert _cmdline_mentions(str(out)) == []
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] is False and s["end_reason"].startswith("interrupted")
    assert all(p["exit_code"] is not None for p in s["processes"])
