"""strategy.early_abandon = "return" (shoal.vehicle.retrace): a vehicle that moved on a plan
made before it saw the agreement goes back to where it scanned when the epoch ends unagreed.

Properties: the trail wrapper is transparent (same requests, results, return value); the way
back retraces the moves in reverse and ends at the scan spot; in a swarm whose epoch is
dropped after early commits, each early mover rescans where it scanned before (and with
"stay" where it got to: the test can fail), every plan of an epoch is the same, and the
swarm converges on seeds.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from shoal.vehicle.primitives import Move, MoveResult, Turn, Wait
from shoal.vehicle.retrace import MIN_STEP_M, Trail, go_back, way_back

sys.path.insert(0, str(Path(__file__).parent))
from harness import Harness  # noqa: E402
from test_swarm import ALGO, assert_safe, make, planned_same_epoch  # noqa: E402


def _proc():
    got = yield Turn(90.0)
    assert got == "turned"
    got = yield Move(2.0, 0.0)
    assert got == "moved"
    yield Wait(1.0)
    yield Move(1.0, 90.0)
    return "result"


def test_trail_is_transparent_and_records_each_move_start():
    odo = [np.zeros(2)]
    trail = Trail()
    g = trail.track(_proc(), lambda: odo[0])
    reqs = [g.send(None)]
    odo[0] = np.array([0.0, 0.0])
    reqs.append(g.send("turned"))
    odo[0] = np.array([2.0, 0.0])
    reqs.append(g.send("moved"))
    reqs.append(g.send(3.0))
    with pytest.raises(StopIteration) as stop:
        g.send(None)
    assert stop.value.value == "result"
    assert [type(r).__name__ for r in reqs] == ["Turn", "Move", "Wait", "Move"]
    assert [tuple(p) for p in trail.points] == [(0.0, 0.0), (2.0, 0.0)]


def test_closing_the_trail_closes_the_procedure():
    closed = []

    def proc():
        try:
            yield Move(1.0, 0.0)
        finally:
            closed.append(True)

    g = Trail().track(proc(), lambda: np.zeros(2))
    g.send(None)
    g.close()
    assert closed == [True]


@pytest.mark.parametrize("seed", range(5))
def test_way_back_retraces_in_reverse_and_ends_at_the_scan_spot(seed):
    rng = np.random.default_rng(seed)
    pts = [np.zeros(2)] + [rng.normal(0, 3, 2) for _ in range(4)]
    pts.insert(2, pts[1] + 0.01)  # a turn in place: no waypoint of its own
    here = rng.normal(0, 3, 2)
    way = way_back(pts, here)
    assert np.allclose(way[-1], 0.0)
    idx = [next(k for k, p in enumerate(pts) if np.array_equal(p, w)) for w in way[:-1]]
    assert idx == sorted(idx, reverse=True)  # trail points, latest first
    for p in pts:  # every move start is passed (or was within MIN_STEP_M of one kept)
        assert min(math.dist(p, w) for w in [here, *way]) < MIN_STEP_M + 1e-12
    steps = [here, *way]
    assert all(math.dist(a, b) >= MIN_STEP_M for a, b in zip(steps, steps[1:], strict=False))


def _drive(proc, pos, stop_after=None):
    """Run go_back against an exact world: each Move moves ``pos`` by its vector."""
    req, n = proc.send(None), 0
    try:
        while True:
            n += 1
            state = "stopped" if stop_after is not None and n > stop_after else "done"
            if state == "done":
                a = math.radians(req.heading_deg)
                pos += req.distance_m * np.array([math.cos(a), math.sin(a)])
            req = proc.send(MoveResult(state, req.distance_m, False))
    except StopIteration as stop:
        return stop.value


def test_go_back_lands_on_the_scan_spot_and_stops_at_a_stopped_move():
    trail = Trail()
    trail.points[:] = [np.zeros(2), np.array([3.0, 0.0]), np.array([3.0, 2.0])]
    pos = np.array([1.0, 4.0])
    assert _drive(go_back(trail, lambda: pos), pos) == 3  # (3, 2), (3, 0), the spot
    assert np.allclose(pos, 0.0)
    pos = np.array([1.0, 4.0])
    assert _drive(go_back(trail, lambda: pos), pos, stop_after=1) == 2
    assert np.allclose(pos, (3.0, 2.0))


# ------------------------------------------------------------------ a swarm
def _dropped_epoch(seed: int, mode: str):
    """6 vehicles, commit = "complete": one member is killed once every other holds its
    table but before it completed its own set (it never announces a digest, so nobody can
    see the agreement); the others plan early and move until it is declared lost."""
    sc, poses = make(6, seed, strategy={"heartbeat_s": 4.0, "lost_after_s": 15.0,
                                        "commit": "complete", "settle_wait": "heard",
                                        "early_abandon": mode})
    h = Harness(sc, poses, seed=seed, algo=ALGO)
    scan_spot: dict[int, np.ndarray] = {}

    def held_by_all(h, w):
        sh = h.vehicles[w].sharing
        return (sh is not None and sh.digest is None and all(
            h.vehicles[v].sharing is not None and w in h.vehicles[v].sharing.tables
            for v in h.ids if v != w))

    def victim_found(h):
        for v in h.ids:  # where each is once its scan is done (it waits there to plan)
            if v not in scan_spot and h.vehicles[v].last_scan is not None:
                scan_spot[v] = np.array(h.positions()[v])
        return any(held_by_all(h, w) for w in h.ids)

    h.run(300, stop=victim_found, every=0.1)
    victims = [w for w in h.ids if held_by_all(h, w)]
    assert victims, "set-up: no member still incomplete once all others held its table"
    h.kill(victims[0])
    at_rescan: dict[int, np.ndarray] = {}
    first = {v: h.vehicles[v].last_scan for v in h.ids}

    def rescanned(h):  # where each is when its next scan is done (a scan turns in place)
        for v in h.live():
            veh = h.vehicles[v]
            if v not in scan_spot and veh.last_scan is not None:  # a late epoch-0 scan
                scan_spot[v], first[v] = np.array(h.positions()[v]), veh.last_scan
            if v not in at_rescan and veh.last_scan is not first[v]:
                at_rescan[v] = np.array(h.positions()[v])
        return len(at_rescan) == len(h.live())

    h.run(h.t + 400, stop=rescanned, every=0.1)
    moved = {v for v in h.live() if (0, 0) in h.vehicles[v].plans}
    return h, scan_spot, at_rescan, moved


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_early_movers_rescan_where_they_scanned(seed):
    h, spot, at, early = _dropped_epoch(seed, "return")
    assert early, "set-up: nobody planned before the epoch was dropped"
    for v in early:  # back within the dead reckoning's error of the epoch-0 scan spot
        assert math.dist(at[v], spot[v]) < 0.3, (v, at[v], spot[v])
    assert sum(h.vehicles[v].counters["retrace_moves"] for v in early) > 0
    h.run(h.t + 1200, stop=lambda h: h.all_in(("arrived",)) and planned_same_epoch(h))
    assert h.all_in(("arrived",)) and planned_same_epoch(h), h.phases()
    assert_safe(h)
    assert sorted(h.vehicles[h.live()[0]].plan.members) == h.live()


def test_with_stay_the_early_movers_rescan_where_they_got_to():
    """The same case with ``early_abandon = "stay"``: at least one early mover rescans far
    from its scan spot (what "return" removes; the property above can fail)."""
    h, spot, at, early = _dropped_epoch(1, "stay")
    assert early
    assert max(math.dist(at[v], spot[v]) for v in early) > 1.0
    assert all(h.vehicles[v].counters["retrace_moves"] == 0 for v in h.live())
