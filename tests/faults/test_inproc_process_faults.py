"""Process faults in-process (deterministic: the same plan every time), where the victim
can be chosen by its role: the apex (ord 0, the paper's leader) is killed mid-transit and
after arrival; restart and pause as in the multi-process tests."""

import pytest

from shoal.launch.experiments import faults as fault_runs

from .conftest import N, assert_safe_and_accounted, final_plan, small

SEEDS = (1, 2, 3)


def _apex(seed, tmp_path) -> int:
    r = fault_runs.run_inproc(small(seed), tmp_path / "clean")
    return next(v["id"] for v in r["vehicles"] if v["ord"] == 0)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("at", [28, 45])
def test_killing_the_leader_rebuilds_with_a_new_apex(seed, at, tmp_path):
    leader = _apex(seed, tmp_path)
    r = fault_runs.run_inproc(small(seed, [f"kill:{leader}@{at}"]), tmp_path / "kill")
    assert r["crash"] is None and r["converged"] and r["liveness"]["ok"]
    survivors = [v for v in range(1, N + 1) if v != leader]
    plan = final_plan(r)
    assert r["members"] == survivors and sorted(plan) == survivors
    assert sorted(plan.values()) == list(range(N - 1))  # someone else holds ord 0 now
    assert r["process_faults"] == [{"t": pytest.approx(at), "kind": "kill", "vehicle": leader}]
    assert_safe_and_accounted(r)


@pytest.mark.parametrize("seed", SEEDS)
def test_restart_and_pause_in_process(seed, tmp_path):
    leader = _apex(seed, tmp_path)
    other = leader % N + 1
    s = small(seed, [f"kill:{leader}@28", f"restart:{leader}@70", f"pause:{other}:20@90"])
    r = fault_runs.run_inproc(s, tmp_path / "rp")
    assert r["crash"] is None and r["converged"] and r["liveness"]["ok"]
    assert r["members"] == list(range(1, N + 1))
    assert sorted(final_plan(r).values()) == list(range(N))
    assert_safe_and_accounted(r)
