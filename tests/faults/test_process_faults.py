"""Process faults with real processes (``shoal run --fault``): SIGKILL, restart, SIGSTOP /
SIGCONT of agents, applied by the launcher at the world's sim time, 3 seeds each.

Victims: the coordinator (the lowest id, also the frame's anchor) and others; which of
them holds the apex varies between multi-process runs (frame timing), so the kill of the
apex (ord 0, the paper's leader) is tested deterministically in-process
(test_inproc_process_faults.py)."""

import pytest

from shoal.launch.analysis import recorder

from .conftest import N, assert_safe_and_accounted, final_plan

pytestmark = pytest.mark.system



def _common(r, s, out):
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert s["converged"] and s["end_reason"] == "formation complete"
    assert s["liveness"]["ok"], s["liveness"]
    assert_safe_and_accounted(s)
    events = [(m.t, m.detail) for topic, m, _, _ in recorder.read(out / "run.mcap")
              if topic.endswith("/world/event") and m.kind == "fault"]
    for f in s["faults_planned"]:  # every planned fault is in the recording at its time
        mine = [t for t, d in events if d.get("kind") == f["kind"]
                and d.get("vehicle") == f["vehicle"]]
        assert mine and f["at_s"] <= mine[0] < f["at_s"] + 2.0, (f, events)
    return {p["name"] + (f".{p['incarnation']}" if p.get("incarnation") else ""): p
            for p in s["processes"]}


@pytest.mark.parametrize("seed, victim, at", [(1, 4, 30), (2, 1, 30), (3, 3, 40)])
def test_kill_any_vehicle_survivors_rebuild_with_n_minus_1(run_small, seed, victim, at):
    r, s, out = run_small(seed, "--fault", f"kill:{victim}@{at}")
    procs = _common(r, s, out)
    survivors = [v for v in range(1, N + 1) if v != victim]
    assert s["members"] == survivors and s["epoch"] >= 1
    plan = final_plan(s)
    assert sorted(plan) == survivors and sorted(plan.values()) == list(range(N - 1))
    killed = procs[f"agent-{victim}"]
    assert killed["exit_code"] == -9 and killed["expected"] == "fault kill"
    assert all(p["exit_code"] == 0 for name, p in procs.items() if name != f"agent-{victim}")
    mine = [m.t for topic, m, _, _ in recorder.read(out / "run.mcap")
            if topic.endswith(f"agent/{victim}/status")]
    kill_t = next(f["t"] for f in s["faults"] if f.get("kind") == "kill")
    assert mine and min(mine) < kill_t and max(mine) <= kill_t + 3.0  # alive, then silent


@pytest.mark.parametrize("seed, victim, kill_at", [(1, 2, 30), (2, 4, 30), (3, 4, None)])
def test_a_restarted_vehicle_rejoins_and_the_formation_completes_with_n(run_small, seed, victim,
                                                                        kill_at):
    extra = ["--fault", f"restart:{victim}@60"]
    if kill_at is not None:
        extra += ["--fault", f"kill:{victim}@{kill_at}"]
    r, s, out = run_small(seed, *extra)  # seed 3: a crash-restart of the live apex
    procs = _common(r, s, out)
    assert s["members"] == list(range(1, N + 1)) and s["epoch"] >= 1
    assert sorted(final_plan(s).values()) == list(range(N))
    assert procs[f"agent-{victim}"]["exit_code"] == -9
    assert procs[f"agent-{victim}.1"]["exit_code"] == 0  # the new incarnation, same creds
    v = next(x for x in s["vehicles"] if x["id"] == victim)
    assert v["phase"] == "arrived" and v["epoch"] == s["epoch"]


@pytest.mark.parametrize("seed, victim, dur", [(1, 3, 30), (2, 5, 30), (3, 2, 6)])
def test_a_paused_vehicle_catches_up(run_small, seed, victim, dur):
    r, s, out = run_small(seed, "--fault", f"pause:{victim}:{dur}@25")
    procs = _common(r, s, out)
    assert all(p["exit_code"] == 0 for p in procs.values())
    assert procs[f"agent-{victim}"]["signals_sent"][:2] == ["SIGSTOP", "SIGCONT"]
    assert s["members"] == list(range(1, N + 1))
    assert sorted(final_plan(s).values()) == list(range(N))
    v = next(x for x in s["vehicles"] if x["id"] == victim)
    assert v["phase"] == "arrived" and v["epoch"] == s["epoch"]
    if dur < 12:  # shorter than lost_after_s: nobody noticed, it resumed its own plan
        assert s["epoch"] == 0


def test_a_world_fault_from_the_command_line_reaches_the_world_and_the_record(run_small):
    r, s, out = run_small(1, "--fault", "partition:1,2|3,4,5:20@10")
    _common(r, s, out)
    assert s["traffic"]["packets_dropped"].get("partition", 0) > 0
    applied = [f for f in s["faults"] if f["event"] == "fault"]
    assert applied[0]["kind"] == "partition" and applied[0]["t"] == pytest.approx(10.0)
