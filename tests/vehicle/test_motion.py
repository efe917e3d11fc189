"""One vehicle among fixed neighbours: ADWCC converges (Alg. 2), a U-shaped trap is escaped,
transit detects an obstacle in its path, and the loop gives up after max_loops."""

import sys
from pathlib import Path

import numpy as np
import pytest

from shoal import pattern, scenario
from shoal.rng import stream
from shoal.vehicle.machine import Vehicle
from shoal.vehicle.motion import obstacle_vectors
from shoal.vehicle.planning import EpochPlan
from shoal.vehicle.primitives import corridor_hits

sys.path.insert(0, str(Path(__file__).parent))
from harness import Harness, Statue  # noqa: E402
from standins import algorithms  # noqa: E402

ALGO = algorithms()
N, ME = 6, 6


def setup(start, circles=(), seed=0, img_sd=0.0, **strategy):
    sc = scenario.from_dict({"name": "m", "seed": seed, "swarm": {
        "count": N, "positions": [[0.0, 0.0, 0.0]] * N}, "strategy": strategy,
        "camera": {"dropout": 0.1}})
    slots = pattern.make_pattern("pyramid", sc.pattern.d_e, sc.pattern.phi_e_deg).slots(N).xy
    slot = {v: tuple(map(float, slots[v - 1])) for v in range(1, N + 1)}
    poses = {v: (*slot[v], 90.0) for v in range(1, N)}
    poses[ME] = (float(start[0]), float(start[1]), 0.0)
    pos = {v: poses[v][:2] for v in poses}
    d = np.subtract(slot[ME], pos[ME])
    legs = {v: (0.0, 0.0) for v in range(1, N)}
    legs[ME] = (float(np.hypot(*d)), float(np.degrees(np.arctan2(d[1], d[0])) % 360))
    plan = EpochPlan(epoch=(0, 0), digest=1, members=tuple(range(1, N + 1)), unplaced=(),
                     positions=pos, ord_of={v: v - 1 for v in slot}, slot=slot,
                     parent={v: None for v in slot}, axis_deg=90.0, legs=legs)

    def factory(v):
        return Vehicle(v, sc, stream(seed, "vehicle", v), ALGO) if v == ME else Statue(v)
    h = Harness(sc, poses, circles=circles, seed=seed, vehicle_factory=factory, img_sd=img_sd)
    return sc, h, plan


def dist_to_slot(h, plan):
    b = h.world.bodies[ME]
    return float(np.hypot(b.x - plan.slot[ME][0], b.y - plan.slot[ME][1]))


@pytest.mark.parametrize("seed,offset", [(0, (2.5, -1.5)), (1, (-2.0, 2.0)), (2, (0.5, 3.0)),
                                         (3, (-3.0, -0.5))])
def test_adwcc_converges_among_fixed_neighbours(seed, offset):
    sc, h, plan = setup(np.add((3.5, -6.06), offset), seed=seed)
    start = dist_to_slot(h, plan)
    h.adopt(ME, plan, loop="adwcc")
    h.run(1500, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    assert v.phase == "arrived" and v.outcome == "arrived", v.ctx.log
    # the bounded stop rule: the undamped error (exact here: the neighbours sit on their
    # slots) is below eps_tr when the vehicle stops
    assert dist_to_slot(h, plan) < scenario.eps_tr(sc) < start
    assert v.ctx.loops >= 2 and v.ctx.escapes == 0


def test_adwcc_with_image_noise_stops_near_the_slot():
    sc, h, plan = setup((6.0, -4.0), seed=4, img_sd=0.03)
    h.adopt(ME, plan, loop="adwcc")
    h.run(1500, stop=lambda h: h.vehicles[ME].phase == "arrived")
    assert h.vehicles[ME].outcome == "arrived"
    assert dist_to_slot(h, plan) < 3 * scenario.eps_tr(sc)


def u_trap(cx, cy, half=1.5, depth=3.5, r=0.35, gap=0.05):
    """Circles forming a U whose closed side is at y = cy, arms going down to cy - depth."""
    step = 2 * r + gap
    xs = np.arange(cx - half, cx + half + 1e-9, step)
    ys = np.arange(cy - step, cy - depth - 1e-9, -step)
    bottom = [(x, cy, r) for x in xs]
    arms = [(cx + s * half, y, r) for s in (-1, 1) for y in ys]
    return bottom + arms


@pytest.mark.parametrize("seed,hampered", [(0, "adwcc"), (1, "adwcc"), (0, "detour"),
                                           (1, "detour")])
def test_vehicle_walled_in_by_a_concave_obstacle_escapes(seed, hampered):
    """The paper's way (ADWCC loops, escape when stuck) and the detour (around the U, then
    the leg) both get out of the trap to the slot without touching a rock."""
    sx, sy = 3.5, -6.06
    circles = u_trap(sx, sy - 2.0)
    sc, h, plan = setup((sx, sy - 4.0), circles=circles, seed=seed, hampered=hampered)
    h.adopt(ME, plan)  # the whole mission: transit, hampered, (detour), ADWCC, escape
    h.run(3000, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    assert v.outcome == "arrived", v.ctx.log
    assert v.ctx.hampered
    assert (v.ctx.escapes if hampered == "adwcc" else v.ctx.detours) >= 1, v.ctx.log
    assert dist_to_slot(h, plan) < 2 * scenario.eps_tr(sc)
    path = np.array(h.world.path[ME])
    c = np.array(circles)
    gap = np.hypot(path[:, None, 0] - c[None, :, 0], path[:, None, 1] - c[None, :, 1]) - c[:, 2]
    assert gap.min() > 0  # never inside a rock


@pytest.mark.parametrize("settle", ["none", "adwcc"])
def test_transit_without_obstacles_is_not_hampered(settle):
    """Open water, exact world: the leg ends on the slot; without settle (the paper) no loop
    runs, with settle one loop confirms the spot and stops."""
    sc, h, plan = setup((8.0, -9.0), settle=settle)
    h.adopt(ME, plan)
    h.run(600, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    assert v.outcome == "arrived" and not v.ctx.hampered
    assert v.ctx.loops == (0 if settle == "none" else 1), v.ctx.log
    assert dist_to_slot(h, plan) < 1e-6


def test_gives_up_after_max_loops_and_reports_it():
    sx, sy = 3.5, -6.06
    # a closed ring: no way out, nobody in view
    ring = [(sx + 1.6 * np.cos(a), sy - 4 + 1.6 * np.sin(a), 0.35)
            for a in np.linspace(0, 2 * np.pi, 15, endpoint=False)]
    sc, h, plan = setup((sx, sy - 4.0), circles=ring, max_loops=4)
    h.adopt(ME, plan)
    h.run(3000, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    assert v.phase == "arrived" and v.outcome == "gave_up" and v.ctx.gave_up
    assert v.ctx.loops == 4 and "gave up" in v.status().note


def test_corridor_and_obstacle_clusters():
    pts = np.array([[1.0, 0.1], [1.0, 0.5], [3.0, 0.0], [-1.0, 0.0], [0.5, -0.2]])
    hits = corridor_hits(pts, 0.0, 2.0, 0.3)
    assert hits.tolist() == [True, False, False, False, True]
    assert corridor_hits(pts, 90.0, 2.0, 0.3).tolist() == [False, False, False, False, False]
    wall = np.column_stack([np.full(20, 2.0), np.linspace(-1, 1, 20)])
    other = np.array([[-3.0, 0.0], [-3.0, 0.1]])
    ob = obstacle_vectors(np.vstack([wall, other]), link=0.45)
    assert len(ob) == 2  # one vector per obstacle, its nearest point
    ob = ob[np.argsort(ob[:, 0])]
    assert tuple(ob[0]) == (-3.0, 0.0)
    assert ob[1, 0] == 2.0 and abs(ob[1, 1]) == pytest.approx(np.abs(wall[:, 1]).min())


def test_slot_on_a_rock_is_approached_and_reported_blocked():
    """TOLC put the slot inside a rock: the vehicle gets as close as its standoff allows,
    stops there as 'slot blocked' instead of escaping forever, and never enters the rock.
    (The loop's rule alone: blocked_slot "stay"; the re-plan that follows with "replan" is
    tests/vehicle/test_rightofway.py's - here the statues would never answer.)"""
    sx, sy = 3.5, -6.06
    rock = (sx, sy, 0.4)
    sc, h, plan = setup((sx + 3.0, sy - 3.0), circles=[rock], blocked_slot="stay")
    h.adopt(ME, plan)
    h.run(1500, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    assert v.outcome == "arrived" and v.ctx.slot_blocked, v.ctx.log
    assert v.ctx.loops <= 10 and v.ctx.escapes == 0, v.ctx.log
    path = np.array(h.world.path[ME])
    gap = np.hypot(path[:, 0] - sx, path[:, 1] - sy) - rock[2]
    assert gap.min() > 0
    assert dist_to_slot(h, plan) < rock[2] + 1.2  # by the rock, not somewhere else


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_settle_corrects_the_movement_error_of_dead_reckoning(seed):
    """+-30 % movement error: the paper's hybrid ends where dead reckoning puts each vehicle;
    with settle every vehicle loops once the legs near it should be over, and the formation
    ends within 2 eps_tr of its shape (each vehicle stops when the neighbours it sees agree;
    one that stops before a neighbour's last move keeps that offset: not zero)."""
    from test_swarm import ALGO as SWARM_ALGO
    from test_swarm import formation_error, make

    errs = {}
    for settle in ("none", "adwcc"):
        sc, poses = make(6, seed, strategy={"settle": settle})
        h = Harness(sc, poses, seed=seed, algo=SWARM_ALGO, move_frac=0.3)
        h.run(1500, stop=lambda h: h.all_in(("arrived",)))
        assert h.all_in(("arrived",)), h.phases()
        errs[settle] = formation_error(h)
        if settle == "adwcc":
            assert all(h.vehicles[v].ctx.loops >= 1 for v in h.ids)
    eps = scenario.eps_tr(sc)
    assert errs["adwcc"] < 2 * eps and errs["adwcc"] < 0.6 * errs["none"], errs


@pytest.mark.parametrize("loop_scan", ["full", "sector"])
def test_a_free_slot_next_to_a_rock_is_reached(loop_scan):
    """The slot is 0.7 m from a rock: inside the obstacle term's reach (2 r = 1.1 m) but
    free.  The push must not hold the vehicle at an equilibrium short of eps_tr (seen:
    paper-blender-6 seed 3 with full scans looped 109 times at 0.3 m)."""
    sx, sy = 3.5, -6.06
    rock = (sx + 0.7 + 0.4, sy, 0.4)
    sc, h, plan = setup((sx - 2.5, sy - 2.0), circles=[rock], loop_scan=loop_scan,
                        hampered="adwcc")
    h.adopt(ME, plan, loop="adwcc")
    h.run(1500, stop=lambda h: h.vehicles[ME].phase == "arrived")
    v = h.vehicles[ME]
    assert v.outcome == "arrived" and not v.ctx.slot_blocked, v.ctx.log
    assert dist_to_slot(h, plan) < scenario.eps_tr(sc) and v.ctx.loops <= 10, v.ctx.log
