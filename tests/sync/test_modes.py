"""With processes, a run gives the in-process result: at any speed and under load.

The world waits for its slowest vehicle (docs/sync.md), so the same scenario and seed
give the same ``summary.json`` with real processes as in-process, apart from the keys that
name the mode or depend on the wall clock (``DIFFER``); at ``--rtf 5``, ``50`` and ``max``;
and with two busy loops on the two cores.  Real ``shoal run`` processes."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from shoal.launch.analysis.summary import without_wall_clock

SHOAL = (sys.executable, "-m", "shoal.launch.cli")
#: what is allowed to differ between the modes: the mode itself and the rtf asked for
DIFFER = ("mode", "rtf_target", "scenario.run.rtf")


def run(tmp_path, name, scenario, seed, *extra, env=None):
    out = tmp_path / name
    r = subprocess.run([*SHOAL, "run", scenario, "--seed", str(seed), "--out", str(out),
                        "--progress", "never", *extra], capture_output=True, text=True,
                       timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads((out / "summary.json").read_text())


def comparable(summary: dict) -> dict:
    out = without_wall_clock(summary)
    for key in DIFFER:
        *path, last = key.split(".")
        node = out
        for p in path:
            node = node[p]
        node.pop(last, None)
    return out


def first_difference(a, b, path=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            d = first_difference(a.get(k), b.get(k), f"{path}.{k}")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {str(a)[:200]} != {str(b)[:200]}"


@pytest.mark.system
@pytest.mark.parametrize("scenario,seed", [("paper-blender-6", 2), ("paper-matlab-10", 1),
                                           ("paper-matlab-10", 3), ("reef-10", 1)])
def test_processes_give_the_in_process_summary(tmp_path, scenario, seed):
    ip = run(tmp_path, "inproc", scenario, seed, "--inproc")
    mp = run(tmp_path, "proc", scenario, seed, "--rtf", "max")
    assert ip["converged"] and mp["converged"]
    assert first_difference(comparable(ip), comparable(mp)) is None
    rec = mp["recorder"]["tail"]
    assert rec["rx_recorded"] == rec["rx_published"]  # the record lost nothing


@pytest.mark.system
@pytest.mark.parametrize("sets", [("strategy.profile=paper",),
                                  ("strategy.controller=consensus",)])
def test_a_profile_and_the_fair_baseline_resolve_the_same_in_both_modes(tmp_path, sets):
    """The profile is resolved once into scenario.json, which every process reads; the
    consensus baseline's formation-wide stop (a vehicle arriving again) likewise."""
    extra = [x for s in sets for x in ("--set", s)]
    ip = run(tmp_path, "inproc", "paper-blender-6", 2, "--inproc", *extra)
    mp = run(tmp_path, "proc", "paper-blender-6", 2, "--rtf", "max", *extra)
    assert ip["converged"] and mp["converged"]
    assert first_difference(comparable(ip), comparable(mp)) is None
    written = json.loads((tmp_path / "proc" / "scenario.json").read_text())
    assert written["strategy"] == mp["scenario"]["strategy"]
    assert written["strategy"]["profile"] == ("paper" if "profile" in sets[0] else "shoal")


def hog():
    """A busy loop on a core (killed by the caller)."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"],
                            start_new_session=True)


@pytest.mark.system
def test_the_result_does_not_depend_on_the_speed_or_the_load(tmp_path):
    ref = comparable(run(tmp_path, "inproc", "paper-blender-6", 1, "--inproc"))
    for rtf in ("5", "50", "max"):
        got = comparable(run(tmp_path, f"rtf-{rtf}", "paper-blender-6", 1, "--rtf", rtf))
        assert first_difference(ref, got) is None, f"--rtf {rtf}"
    hogs = [hog(), hog()]
    try:
        got = comparable(run(tmp_path, "hogged", "paper-blender-6", 1, "--rtf", "max"))
    finally:
        for h in hogs:
            os.killpg(h.pid, signal.SIGKILL)
            h.wait()
    assert first_difference(ref, got) is None, "with two busy loops"


@pytest.mark.system
def test_process_faults_keep_their_meaning_and_their_result(tmp_path):
    """kill, pause and restart are scheduled by the world at their exact step, so a run
    with them gives the in-process summary too."""
    faults = ["--fault", "kill:3@40", "--fault", "pause:2:10@30", "--fault", "restart:5@50"]
    ip = run(tmp_path, "inproc", "paper-blender-6", 1, "--inproc", *faults)
    mp = run(tmp_path, "proc", "paper-blender-6", 1, "--rtf", "max", *faults)
    assert ip["converged"] and ip["members"] == [1, 2, 4, 5, 6]
    assert first_difference(comparable(ip), comparable(mp)) is None
    sent = {p["name"]: p.get("signals_sent", []) for p in mp["processes"]}
    assert sent["agent-2"][:2] == ["SIGSTOP", "SIGCONT"]


@pytest.mark.system
def test_a_hung_vehicle_is_declared_stalled_and_the_swarm_goes_on(tmp_path):
    """SIGSTOP without a pause fault: after run.stall_grace_s of wall time the world goes
    on without it (shown, counted), instead of hanging the swarm."""
    out = tmp_path / "hang"
    p = subprocess.Popen([*SHOAL, "run", "paper-blender-6", "--out", str(out), "--progress",
                          "never", "--rtf", "10", "--set", "run.stall_grace_s=1.0"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pids = out / "pids.json"
    deadline = time.monotonic() + 60
    while not pids.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(2.0)  # the clock runs
    victim = next(x["pid"] for x in json.loads(pids.read_text()) if x["name"] == "agent-4")
    os.kill(victim, signal.SIGSTOP)
    time.sleep(4.0)
    os.kill(victim, signal.SIGCONT)
    _, stderr = p.communicate(timeout=400)
    s = json.loads((out / "summary.json").read_text())
    stalled = s["world"]["sync"]["stalled"]
    assert [x["vehicle"] for x in stalled] == [4], stderr[-2000:]
    assert 1.0 <= stalled[0]["waited_s"] < 3.0
    assert "vehicle 4 stalled" in (out / "logs" / "world.err").read_text()
    assert s["world"]["sim_s"] > stalled[0]["t"]  # the world went on
    assert s["converged"] and p.returncode == 0, stderr[-2000:]  # and the swarm completed


@pytest.mark.system
def test_a_slow_vehicle_is_waited_for_and_the_result_stays_exact(tmp_path):
    """A vehicle whose plan takes longer than run.stall_grace_s of wall time (here every
    vehicle's first assignment sleeps 4 s against a 1 s grace) says it is busy and is
    waited for: nothing is stalled and the summary is the in-process one.  Before the
    Busy message the world let go of every vehicle (reef-dense-21 on 2 cores: 17 of 21
    stalled at the plan, and two runs of one seed differed).  The launcher's watchdog
    (--stall-timeout, 3 s here) hears the world's Waiting meanwhile and lets it wait
    (clusters-31 on 2 cores: the plan held the clock for over 30 s)."""
    here = os.path.dirname(__file__)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [here, *filter(None, [os.environ.get("PYTHONPATH")])])}
    sets = ["--set", "strategy.assignment=slowassign:factory",
            "--set", "run.stall_grace_s=1.0"]
    ip = run(tmp_path, "inproc", "paper-blender-6", 1, "--inproc", *sets, env=env)
    mp = run(tmp_path, "proc", "paper-blender-6", 1, "--rtf", "max", "--stall-timeout", "3",
             *sets, env=env)
    assert mp["world"]["sync"]["stalled"] == []
    assert ip["converged"] and first_difference(comparable(ip), comparable(mp)) is None
