"""A transit stopped on its route around known rocks (strategy.routes, vehicle/routes.py):
"replan" goes round what it saw and plans the route again, keeping off the known rocks;
"once" hands over to the detour towards the slot (the rule of #14)."""

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from shoal import scenario
from shoal.vehicle import routes

sys.path.insert(0, str(Path(__file__).parent))
from test_motion import ME, dist_to_slot, setup  # noqa: E402

START = (3.5, -18.0)
WALL = [(x, -12.0, 0.3) for x in np.arange(0.5, 6.01, 0.5)]  # known: across the leg


def gaps(path, circles):
    c = np.asarray(circles, dtype=float)
    return np.hypot(path[:, None, 0] - c[None, :, 0], path[:, None, 1] - c[None, :, 1]) - c[:, 2]


@pytest.mark.parametrize("mode,seed", [("replan", 0), ("replan", 1), ("once", 0)])
def test_a_rock_nobody_saw_on_the_route_is_gone_round_and_the_route_planned_again(mode, seed):
    known = [(x, y) for x, y, _ in WALL]
    sc, h, plan = setup(START, seed=seed, routes=mode)
    plan = dataclasses.replace(plan, reef=tuple(known))
    clear = sc.vehicle.width_m / 2 + 0.25 + routes.ROUTE_MARGIN_M  # routes.route_clearance
    way = routes.route(START, plan.slot[ME], known, clear)
    assert len(way) > 1  # the leg is routed round the wall
    mid = (np.asarray(START) + np.asarray(way[0])) / 2  # an unknown rock on the first leg
    unknown = (float(mid[0]), float(mid[1]), 0.4)
    h.world.circles = np.asarray(WALL + [unknown], dtype=float)
    h.adopt(ME, plan)
    h.run(2000, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    path = np.array(h.world.path[ME])
    assert v.outcome == "arrived", v.ctx.log
    assert gaps(path, WALL + [unknown]).min() > 0  # never inside a rock
    assert dist_to_slot(h, plan) < 2 * scenario.eps_tr(sc)
    replanned = any(s.startswith("route re-planned") for s in v.ctx.log)
    if mode == "replan":  # round the unknown rock, then on a new route: never handed over
        assert replanned and v.ctx.detours >= 1 and not v.ctx.hampered, v.ctx.log
        assert v.ctx.escapes == 0, v.ctx.log
        assert gaps(path, WALL).min() >= clear - 0.3 - 0.01  # the new route's clearance
    else:
        assert not replanned and v.ctx.hampered, v.ctx.log
