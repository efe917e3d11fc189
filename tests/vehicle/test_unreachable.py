"""A slot nobody can reach ends the loops by progress (``strategy.unreachable = "stop"``,
shoal.vehicle.loop): a member whose slot lies inside a ring of rocks, seen by no table,
escapes along the ring ``ESCAPE_BUDGET`` times without getting nearer, then stops and calls
the slot unreachable; the rest of the swarm completes.  With ``"loop"`` (before; the
paper profile) the same member is still looping when the others have long arrived.

Not covered (found here, seed 4): a member whose moves are cut at once and whose error
estimate does not change neither moves nor escapes, and loops to ``max_loops``."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from shoal.vehicle.loop import ESCAPE_BUDGET

sys.path.insert(0, str(Path(__file__).parent))
from harness import Harness  # noqa: E402
from test_swarm import ALGO, assert_safe, make  # noqa: E402


def ringed_run(mode, seed, until=1500.0):
    sc, poses = make(6, seed, strategy={"unreachable": mode})
    h = Harness(sc, poses, seed=seed, algo=ALGO)
    h.run(400, stop=lambda h: all(h.vehicles[v].plan is not None for v in h.ids))
    plan = h.vehicles[1].plan
    off = np.mean([np.subtract(poses[v][:2], plan.positions[v]) for v in plan.members], axis=0)
    me = max(plan.members, key=lambda v: (plan.legs[v][0], v))  # it starts outside the ring
    assert plan.legs[me][0] > 4.0
    cx, cy = np.add(plan.slot[me], off)
    a = np.arange(16) * (2 * math.pi / 16)  # 0.45 m rocks 1.18 m apart: no way in
    h.world.circles = np.column_stack([cx + 3.0 * np.cos(a), cy + 3.0 * np.sin(a),
                                       np.full(16, 0.45)])
    h.run(until, stop=lambda h: h.all_in(("arrived",)))
    assert_safe(h)
    return h, me


# (seed 1 left out since the right-of-way waits under commit = "agreed" count from the own
# plan (rightofway.spread): its ringed member then meets the ring at another time and the
# blocked-slot rule calls the slot blocked first, with no escape - the other ending)
@pytest.mark.parametrize("seed", [3, 5])
def test_a_ringed_slot_is_given_up_after_the_escape_budget_and_the_swarm_completes(seed):
    h, me = ringed_run("stop", seed)
    assert h.all_in(("arrived",)), h.phases()
    v = h.vehicles[me].ctx
    assert v.slot_blocked and not v.gave_up
    assert v.escapes >= ESCAPE_BUDGET - 1  # the budget-th escape became the stop
    assert any("slot unreachable" in line for line in v.log)
    assert not any(h.vehicles[o].ctx.gave_up for o in h.ids)  # (a neighbour's slot by the
    # ring may be blocked: that is the other rule)


def test_with_loop_the_ringed_member_keeps_looping():
    h, me = ringed_run("loop", 3, until=900.0)
    assert not h.all_in(("arrived",))
    assert h.vehicles[me].ctx.escapes > ESCAPE_BUDGET and not h.vehicles[me].ctx.slot_blocked
