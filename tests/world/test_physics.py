"""Physics and autopilot, observed through the World and its ground truth (properties)."""

import math

import numpy as np
import pytest

from shoal import scenario, wire
from shoal.world.sim import World


def make(positions, extra="", seed=0, sets=()):
    """A scenario with explicit positions; no movement error unless ``sets`` say so."""
    rows = ", ".join(f"[{x}, {y}, {h}]" for x, y, h in positions)
    return scenario.loads(f"""
name = "phys"
seed = {seed}
[swarm]
count = {len(positions)}
positions = [{rows}]
{extra}
""", ["noise.move_frac=0.0", *sets])


def cmd(w, vid, seq, action):
    w.handle(vid, "cmd", wire.encode(wire.Cmd(src=vid, seq=seq, t=w.t, action=action)))


def last_autopilot(out, vid):
    state = None
    for _, m in out:
        if isinstance(m, wire.Sense) and m.dst == vid:
            state = m.autopilot
    return state


def run_until(w, vid, states, max_s):
    """Step until vehicle vid's autopilot reports one of ``states``; returns the Autopilot."""
    while w.t < max_s:
        ap = last_autopilot(w.step(), vid)
        if ap is not None and ap.state in states:
            return ap
    raise AssertionError(f"no {states} by {max_s} s (state {w.autopilot.state})")


def test_go_reaches_and_holds_max_speed_then_is_done_at_the_distance():
    w = World(make([(0.0, 0.0, 0.0)]), "r")
    cmd(w, 1, 1, wire.Go(distance_m=20.0, heading_deg=0.0))
    speeds = []
    while w.t < 30.0:
        w.step()
        if w.t >= 6.0:
            speeds.append(float(np.linalg.norm(w.physics.vel[0])))
    vmax = w.s.vehicle.max_speed
    assert min(speeds) >= 0.95 * vmax and max(speeds) <= 1.05 * vmax
    ap = run_until(w, 1, ("done",), 80.0)
    assert ap.seq == 1 and ap.travelled_m == pytest.approx(20.0, abs=0.02)
    for _ in range(40):
        w.step()
    x, y = w.physics.pos[0]
    assert x == pytest.approx(20.0, abs=0.03) and abs(y) < 0.01


def test_stop_brakes_within_a_short_distance_and_holds():
    w = World(make([(0.0, 0.0, 0.0)]), "r")
    cmd(w, 1, 1, wire.Go(distance_m=50.0, heading_deg=0.0))
    while w.t < 15.0:
        w.step()
    at_stop = w.physics.pos[0].copy()
    cmd(w, 1, 2, wire.Stop())
    ap = None
    while w.t < 35.0:
        ap = last_autopilot(w.step(), 1) or ap
    assert ap.seq == 2 and ap.state == "stopped"
    assert np.linalg.norm(w.physics.pos[0] - at_stop) < 0.3
    assert np.linalg.norm(w.physics.vel[0]) < 0.01


@pytest.mark.parametrize("yaw", [30.0, 10.0])
def test_turn_respects_yaw_rate_limit_and_ends_within_tolerance(yaw):
    w = World(make([(0.0, 0.0, 10.0)], f"[vehicle]\nyaw_rate_deg_s = {yaw}\n"), "r")
    cmd(w, 1, 1, wire.TurnTo(heading_deg=-160.0))  # 170 deg clockwise
    prev, rates, ap = w.physics.angle[0], [], None
    while ap is None or ap.state != "done":
        ap = last_autopilot(w.step(), 1)
        ap = ap if ap is not None and ap.state == "done" else None
        d = (w.physics.angle[0] - prev + math.pi) % (2 * math.pi) - math.pi
        rates.append(abs(math.degrees(d)) / w.s.world.dt)
        prev = w.physics.angle[0]
        assert w.t < 60
    assert max(rates) <= yaw + 1e-6
    assert w.t == pytest.approx(170.0 / yaw, abs=2 * w.s.world.dt)
    assert abs((math.degrees(w.physics.angle[0]) + 160.0 + 180) % 360 - 180) <= 0.5
    assert np.linalg.norm(w.physics.pos[0]) < 0.01  # turned in place


def test_blocked_against_a_rock_and_against_the_arena_wall():
    rock = "[[obstacles]]\ncircle = { center = [5.0, 0.0], radius = 1.0 }\n"
    w = World(make([(0.0, 0.0, 0.0)], rock), "r")
    cmd(w, 1, 1, wire.Go(distance_m=20.0, heading_deg=0.0))
    ap = run_until(w, 1, ("blocked", "done"), 30.0)
    assert ap.state == "blocked" and ap.reason == "contact"
    assert 3.5 < w.physics.pos[0, 0] < 4.0 and ap.travelled_m < 4.0
    assert (1, 0) in w.physics.contact_max

    wall = "[world]\narena = [[-10.0, -10.0], [10.0, 10.0]]\n"
    w = World(make([(0.0, 0.0, 90.0)], wall), "r")
    cmd(w, 1, 1, wire.Go(distance_m=30.0, heading_deg=90.0))
    ap = run_until(w, 1, ("blocked", "done"), 40.0)
    assert ap.state == "blocked" and 9.5 < w.physics.pos[0, 1] < 10.0


def test_no_progress_against_a_strong_current_is_blocked():
    s = make([(0.0, 0.0, 0.0)], "[world]\ncurrent = [-0.8, 0.0]\n")
    w = World(s, "r")
    cmd(w, 1, 1, wire.Go(distance_m=10.0, heading_deg=0.0))
    ap = run_until(w, 1, ("blocked", "done"), 20.0)
    assert ap.state == "blocked" and ap.reason == "no-progress"
    assert w.t <= 1.0 + 2 * s.vehicle.blocked_after_s


def test_concave_obstacle_is_decomposed_so_the_notch_is_open():
    u = ("[[obstacles]]\npolygon = [[4.0, 4.0], [8.0, 4.0], [8.0, 8.0], [7.0, 8.0], "
         "[7.0, 5.0], [5.0, 5.0], [5.0, 8.0], [4.0, 8.0]]\n")
    w = World(make([(6.0, 11.0, 270.0), (6.0, 14.0, 270.0)], u), "r")
    cmd(w, 1, 1, wire.Go(distance_m=10.0, heading_deg=270.0))
    ap = run_until(w, 1, ("blocked", "done"), 40.0)
    assert ap.state == "blocked"
    # stopped by the U's base (y = 5), not by its convex hull (y = 8)
    assert 5.2 < w.physics.pos[0, 1] < 5.5
    assert abs(w.physics.pos[0, 0] - 6.0) < 0.05


def test_head_on_hulls_record_the_contact_speed_and_both_block():
    w = World(make([(0.0, 0.0, 0.0), (6.0, 0.0, 180.0)]), "r")
    cmd(w, 1, 1, wire.Go(distance_m=10.0, heading_deg=0.0))
    cmd(w, 2, 1, wire.Go(distance_m=10.0, heading_deg=180.0))
    states = {}
    while w.t < 20.0 and len(states) < 2:
        for _, m in w.step():
            if isinstance(m, wire.Sense) and m.autopilot.state == "blocked":
                states[m.dst] = m.autopilot.reason
    assert states == {1: "contact", 2: "contact"}
    speed = w.physics.contact_max[(1, 2)]
    assert 0.9 < speed <= 1.0 + 1e-6
    assert w.report()["max_hull_contact_speed"] == speed


def test_relative_move_error_stays_within_move_frac_and_uses_the_band():
    frac = 0.1
    ratios = []
    for seed in range(5):
        w = World(make([(0.0, 0.0, 0.0)], seed=seed,
                       sets=[f"noise.move_frac={frac}", 'noise.move="relative"']), "r")
        for k in range(5):
            start = w.physics.pos[0].copy()
            heading = 90.0 * k
            cmd(w, 1, k + 1, wire.Go(distance_m=3.0, heading_deg=heading))
            ap = run_until(w, 1, ("done",), w.t + 30.0)
            assert ap.travelled_m == pytest.approx(3.0, abs=0.01)
            ratios.append(float(np.linalg.norm(w.physics.pos[0] - start)) / 3.0)
    ratios = np.array(ratios)
    # + 0.005: the autopilot stops within ARRIVED_M of its dead-reckoned end
    assert np.all(np.abs(ratios - 1.0) <= frac + 0.005), ratios
    assert ratios.min() < 0.97 and ratios.max() > 1.03     # the error really is drawn


@pytest.mark.parametrize("d", [0.5, 3.0, 7.0])
def test_paper_move_error_is_within_move_frac_of_d_e_and_phi_e_whatever_the_leg(d):
    """noise.move = "paper" (the paper's sentence, literally): per leg the end is off by at
    most move_frac x d_e along the track and move_frac x phi_e in heading, however long
    the leg; the odometry reads the commanded leg (the vehicle cannot see its error)."""
    frac, d_e, phi_e = 0.1, 2.5, 20.0
    along, turn = [], []
    for seed in range(4):
        w = World(make([(0.0, 0.0, 0.0)], f"[pattern]\nd_e = {d_e}\nphi_e_deg = {phi_e}\n",
                       seed=seed, sets=[f"noise.move_frac={frac}", 'noise.move="paper"',
                                        "noise.odom_frac=0.0", "noise.compass_deg=0.0"]), "r")
        for k in range(4):
            start = w.physics.pos[0].copy()
            heading = 90.0 * k
            cmd(w, 1, k + 1, wire.Go(distance_m=d, heading_deg=heading))
            odo, end = np.zeros(2), w.t + 60.0
            while w.t < end:
                out = w.step()
                odo += sum((np.array(m.odom) for _, m in out
                            if isinstance(m, wire.Sense) and m.dst == 1), np.zeros(2))
                ap = last_autopilot(out, 1)
                if ap is not None and ap.state == "done":
                    break
            v = w.physics.pos[0] - start
            a = math.radians(heading)
            along.append(float(v @ [math.cos(a), math.sin(a)]) - d)
            turn.append(math.degrees(math.atan2(-v[0] * math.sin(a) + v[1] * math.cos(a),
                                                v @ [math.cos(a), math.sin(a)])))
            assert odo @ [math.cos(a), math.sin(a)] == pytest.approx(d, abs=0.03)
            assert abs(-odo[0] * math.sin(a) + odo[1] * math.cos(a)) < 0.03
    along, turn = np.array(along), np.array(turn)
    # + 0.02 m / 0.6 deg: the autopilot's arrival tolerance and steering error
    assert np.all(np.abs(along) <= frac * d_e + 0.02), along
    assert np.all(np.abs(turn) <= frac * phi_e + 0.6), turn
    assert np.ptp(along) > 0.5 * frac * d_e and np.ptp(turn) > 0.5 * frac * phi_e  # drawn


def test_physical_move_error_is_a_per_hull_scale():
    s = make([(0.0, 0.0, 0.0), (0.0, 5.0, 0.0)],
             seed=4, sets=['noise.move="physical"', "noise.speed_scale_sd=0.05"])
    w = World(s, "r")
    scale = w.autopilot.scale.copy()
    assert scale[0] != scale[1]
    for vid in (1, 2):
        cmd(w, vid, 1, wire.Go(distance_m=5.0, heading_deg=0.0))
    while w.t < 30.0:
        w.step()
    for k in range(2):
        true = w.physics.pos[k, 0]
        assert true == pytest.approx(5.0 / scale[k], abs=0.02)


def test_a_cross_current_within_thrust_is_compensated_on_track_and_at_hold():
    w = World(make([(0.0, 0.0, 0.0)], "[world]\ncurrent = [0.0, 0.2]\n"), "r")
    cmd(w, 1, 1, wire.Go(distance_m=10.0, heading_deg=0.0))
    worst = 0.0
    ap = None
    while ap is None or ap.state != "done":
        ap = last_autopilot(w.step(), 1) or ap
        worst = max(worst, abs(w.physics.pos[0, 1]))
        assert w.t < 60
    assert worst < 0.15 and w.physics.pos[0, 0] == pytest.approx(10.0, abs=0.05)
    held = w.physics.pos[0].copy()
    for _ in range(400):   # 20 s holding against the current
        w.step()
    assert np.linalg.norm(w.physics.pos[0] - held) < 0.1


def test_autopilot_reports_are_always_valid_on_the_wire_even_when_pushed_back():
    """A hull pushed backwards has negative progress; its report must still decode."""
    import numpy as np

    from shoal import wire
    from shoal.world.autopilot import Autopilots

    ap = Autopilots.__new__(Autopilots)
    ap.seq = np.array([3])
    ap.state = ["running"]
    ap.travelled = np.array([-0.25])
    ap.reason = [""]
    report = ap.status(0)
    assert report.travelled_m == 0.0
    sense = wire.Sense(dst=1, t=1.0, compass_deg=0.0, autopilot=report)
    assert wire.decode(wire.encode(sense), wire.Sense) == sense
