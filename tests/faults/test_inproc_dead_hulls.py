"""A killed vehicle's hull stays where it stopped; the rebuilt formation must keep clear of
it.  Every victim position (ids 1..5), 3 seeds, in-process (deterministic): the run
completes within the liveness budget with N-1 members in N-1 distinct slots, no survivor
ends within the slot clearance of the dead hull (less the stop tolerance of the loops and
the image noise of its place), no hard hull contact, safe and exactly accounted."""

import json
import math

import pytest

from shoal.launch.experiments import faults as fault_runs
from shoal.scenario import eps_tr
from shoal.vehicle.planning import hull_clearance

from .conftest import N, assert_safe_and_accounted, final_plan, small

SEEDS = (1, 2, 3)
#: what the survivors' final distance to the dead hull may fall short of the planned
#: clearance: the loops stop within eps_tr of the slot as they see it, and the dead hull's
#: place in the common frame carries the image noise of its sightings (~0.1 d_e)
SLACK = 0.05  # x d_e
#: bench/faults.py kill runs (seed: victim seed % 5 + 1 at 12 + 7 seed % 30 s) whose new
#: pattern put a slot on the dead hull before the planner kept clear of it: they timed out
BENCH_SEEDS = (2, 14, 19)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("victim", range(1, N + 1))
def test_a_kill_anywhere_completes_clear_of_the_dead_hull(seed, victim, tmp_path):
    check_kill(seed, victim, 12 + (7 * (seed + victim)) % 30, tmp_path)


@pytest.mark.parametrize("seed", BENCH_SEEDS)
def test_the_kills_that_used_to_put_a_slot_on_the_dead_hull(seed, tmp_path):
    check_kill(seed, seed % N + 1, 12 + (7 * seed) % 30, tmp_path)


def check_kill(seed, victim, at, tmp_path):
    """Kill ``victim`` at ``at`` s (scan, share, transit or after arrival) and check."""
    s = small(seed, [f"kill:{victim}@{at}"])
    r = fault_runs.run_inproc(s, tmp_path / "kill")
    assert r["crash"] is None and r["converged"] and r["liveness"]["ok"], r["liveness"]
    survivors = [v for v in range(1, N + 1) if v != victim]
    plan = final_plan(r)
    assert r["members"] == survivors and sorted(plan) == survivors
    assert sorted(plan.values()) == list(range(N - 1))
    world = json.loads((tmp_path / "kill" / "world.json").read_text())  # true positions
    final = {v: (x, y) for v, x, y, _ in world["final"]}
    gap = min(math.dist(final[victim], final[v]) for v in survivors)
    assert gap >= hull_clearance(s) - eps_tr(s) - SLACK * s.pattern.d_e, gap
    assert r["safety"]["contact_violations"] == []
    assert_safe_and_accounted(r)
