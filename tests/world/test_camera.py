"""The geometric camera: occlusion, field of view and range, noise bounds, dropout, misread.

Oracles are independent of the camera code: line of sight by shoal.obstacles (pure numpy),
field of view by plain angles.
"""

import math

import numpy as np
import pytest

from shoal import obstacles as obs
from shoal import scenario, wire
from shoal.world.sim import World

EXACT = ["noise.img_frac=0.0", "noise.compass_deg=0.0", "camera.dropout=0.0"]
CERTAIN = ["camera.falloff_start=1.0", "camera.p_at_range=1.0"]


def make(positions, extra="", sets=(), seed=0):
    rows = ", ".join(f"[{x}, {y}, {h}]" for x, y, h in positions)
    return scenario.loads(f"""
name = "cam"
seed = {seed}
[swarm]
count = {len(positions)}
positions = [{rows}]
{extra}
""", list(sets))


def frames(w, k, n):
    return [w.cameras.take(k, i, w.t, w.compass.read(k, w.physics.angle[k])) for i in range(n)]


def seen(frame_list):
    return {d.id for f in frame_list if f.ok for d in f.neighbours}


def test_rock_or_hull_between_two_vehicles_hides_them():
    rock = "[[obstacles]]\ncircle = { center = [2.5, 0.0], radius = 0.5 }\n"
    # vehicle 3, off to the side and looking away, keeps the camera graph connected
    pos = [(0.0, 0.0, 0.0), (5.0, 0.0, 180.0), (2.5, 3.0, 90.0)]
    hidden = World(make(pos, rock, EXACT + CERTAIN), "r")
    assert seen(frames(hidden, 0, 50)) == set() and seen(frames(hidden, 1, 50)) == set()
    clear = World(make(pos, "", EXACT + CERTAIN), "r")
    assert seen(frames(clear, 0, 5)) == {2} and seen(frames(clear, 1, 5)) == {1}
    # a third hull in the line of sight hides as well, and is itself seen
    four = World(make(pos + [(2.5, 0.0, 90.0)], "", EXACT + CERTAIN), "r")
    assert seen(frames(four, 0, 20)) == {4}


def hull_polygons(w):
    c, s = np.cos(w.physics.angle), np.sin(w.physics.angle)
    hx, hy = w.physics.half
    corners = np.array([[hx, hy], [hx, -hy], [-hx, -hy], [-hx, hy]])
    out = []
    for k in range(w.physics.n):
        rot = np.array([[c[k], -s[k]], [s[k], c[k]]])
        out.append(w.physics.pos[k] + corners @ rot.T)
    return out


def random_scene(seed, n=12):
    rng = np.random.default_rng(seed)
    rocks = "".join(
        f"[[obstacles]]\ncircle = {{ center = [{x:.3f}, {y:.3f}], radius = {r:.3f} }}\n"
        for x, y, r in zip(rng.uniform(-6, 6, 3), rng.uniform(-6, 6, 3), rng.uniform(0.3, 1.0, 3),
                           strict=True))
    s = scenario.loads(f"""
name = "scene"
seed = {seed}
[swarm]
count = {n}
spawn = {{ area = [[-7.0, -7.0], [7.0, 7.0]], min_separation = 1.0 }}
{rocks}
""", EXACT + CERTAIN + ["camera.range_m=6.0"])
    return World(s, "r")


@pytest.mark.parametrize("seed", range(8))
def test_nothing_outside_fov_range_or_line_of_sight_is_reported_and_all_clear_is(seed):
    w = random_scene(seed)
    cam = w.s.camera
    polys = hull_polygons(w)
    half = math.radians(cam.hfov_deg) / 2
    checked_in = 0
    for k in range(w.physics.n):
        f = frames(w, k, 1)[0]
        assert f.ok
        th = w.physics.angle[k]
        eye = w.physics.pos[k] + w.physics.half[0] * np.array([math.cos(th), math.sin(th)])
        got = {d.id: d for d in f.neighbours}
        for j in range(w.physics.n):
            if j == k:
                continue
            vid = w.ids[j]
            rel = w.physics.pos[j] - eye
            dist = float(np.linalg.norm(rel))
            bearing = (math.atan2(rel[1], rel[0]) - th + math.pi) % (2 * math.pi) - math.pi
            corner_rel = polys[j] - eye
            corner_b = (np.arctan2(corner_rel[:, 1], corner_rel[:, 0]) - th + math.pi) \
                % (2 * math.pi) - math.pi
            corner_fwd = corner_rel @ np.array([math.cos(th), math.sin(th)])
            front = corner_b[corner_fwd > 0]   # the hull's angular span overlaps the FOV
            in_fov = len(front) > 0 and front.max() >= -half - 1e-9 and front.min() <= half + 1e-9
            blockers = [obs.Obstacle(polygon=tuple(map(tuple, polys[m])))
                        for m in range(w.physics.n) if m not in (j, k)]
            los = not obs.segments_blocked(eye, w.physics.pos[j],
                                           list(w.s.obstacles) + blockers)[0]
            if vid in got:
                assert in_fov and cam.min_range_m <= dist <= cam.range_m and los
                d = got[vid]   # exact mode: the detection is the true relative position
                true = w.physics.pos[j] - w.physics.pos[k]
                assert d.x == pytest.approx(true[0], abs=1e-6)
                assert d.y == pytest.approx(true[1], abs=1e-6)
            elif abs(bearing) < half - 0.02 and dist < cam.range_m - 0.05 and los:
                raise AssertionError(f"vehicle {vid} in plain view of {w.ids[k]} not reported")
            if abs(bearing) < half - 0.02 and dist < cam.range_m - 0.05 and los:
                checked_in += 1
    assert checked_in > 0


def test_paper_noise_within_bounds_and_compass_error_rotates_detections():
    pos = [(0.0, 0.0, 0.0), (4.0, 1.0, 0.0), (3.0, -1.5, 0.0), (5.5, 0.0, 0.0)]
    bias = 20.0
    w = World(make(pos, "", ["noise.compass_deg=0.0", "camera.dropout=0.0",
                             f"noise.compass_bias_deg={bias}", *CERTAIN]), "r")
    d_e, phi_e = w.s.pattern.d_e, math.radians(w.s.pattern.phi_e_deg)
    f = w.s.noise.img_frac
    errs_r, errs_b = [], []
    for fr in frames(w, 0, 300):
        assert fr.heading_deg == pytest.approx(bias)
        for d in fr.neighbours:
            true = w.physics.pos[d.id - 1] - w.physics.pos[0]
            er = math.hypot(d.x, d.y) - float(np.linalg.norm(true))
            eb = math.atan2(d.y, d.x) - math.atan2(true[1], true[0]) - math.radians(bias)
            eb = (eb + math.pi) % (2 * math.pi) - math.pi
            errs_r.append(er)
            errs_b.append(eb)
    errs_r, errs_b = np.abs(errs_r), np.abs(errs_b)
    assert len(errs_r) == 900
    assert errs_r.max() <= f * d_e + 1e-9 and errs_b.max() <= f * phi_e + 1e-9
    assert errs_r.max() > 0.9 * f * d_e and errs_b.max() > 0.9 * f * phi_e


def test_pixel_mode_is_exact_without_pixel_noise_and_close_with_it():
    pos = [(0.0, 0.0, 30.0), (4.0, 2.0, 0.0), (2.0, 3.5, 0.0)]
    base = ["noise.image=\"pixel\"", "noise.compass_deg=0.0", "camera.dropout=0.0", *CERTAIN]
    w = World(make(pos, "", [*base, "noise.pixel_px=0.0"]), "r")
    for d in frames(w, 0, 1)[0].neighbours:
        true = w.physics.pos[d.id - 1] - w.physics.pos[0]
        assert (d.x, d.y) == pytest.approx(tuple(true), abs=1e-6)
    w = World(make(pos, "", [*base, "noise.pixel_px=1.0"]), "r")
    rel_err = []
    for fr in frames(w, 0, 200):
        for d in fr.neighbours:
            true = w.physics.pos[d.id - 1] - w.physics.pos[0]
            rel_err.append(math.hypot(d.x - true[0], d.y - true[1]) / np.linalg.norm(true))
    assert len(rel_err) == 400
    assert 0.0 < np.mean(rel_err) < 0.05


def test_dropout_rate_matches_over_many_frames():
    w = World(make([(0.0, 0.0, 0.0), (3.0, 0.0, 0.0)], "", ["camera.dropout=0.3"]), "r")
    fr = frames(w, 0, 3000)
    rate = sum(not f.ok for f in fr) / len(fr)
    assert abs(rate - 0.3) < 0.03
    assert all(f.neighbours == () for f in fr if not f.ok)


def test_misread_replaces_ids_with_another_vehicle():
    pos = [(0.0, 0.0, 0.0), (3.0, 0.5, 0.0), (3.0, -0.5, 0.0), (-3.0, 0.0, 0.0)]
    w = World(make(pos, "", [*EXACT, *CERTAIN, "camera.misread_p=1.0"]), "r")
    for fr in frames(w, 0, 50):
        assert len(fr.neighbours) == 2
        for d in fr.neighbours:
            true = next(j + 1 for j in (1, 2) if abs(w.physics.pos[j, 1] - d.y) < 1e-6)
            assert d.id not in (true, 1) and 1 <= d.id <= 4
    w = World(make(pos, "", [*EXACT, *CERTAIN]), "r")
    w.apply_fault({"kind": "misread", "vehicle": 1, "value": 0.3, "duration_s": 100.0})
    n = bad = 0
    for fr in frames(w, 0, 1000):
        for d in fr.neighbours:
            n += 1
            bad += abs(w.physics.pos[d.id - 1, 1] - d.y) > 1e-6
    assert abs(bad / n - 0.3) < 0.04


def test_obstacle_points_lie_on_the_rock_surface_within_view():
    rock = "[[obstacles]]\ncircle = { center = [4.0, 0.5], radius = 1.0 }\n"
    w = World(make([(0.0, 0.0, 0.0), (-3.0, 0.0, 180.0)], rock, EXACT), "r")
    fr = frames(w, 0, 1)[0]
    pts = np.array(fr.obstacles)
    assert len(pts) > 5
    centre = np.array([4.0, 0.5]) - w.physics.pos[0]
    assert np.allclose(np.linalg.norm(pts - centre, axis=1), 1.0, atol=1e-6)
    eye = np.array([w.physics.half[0], 0.0])
    ang = np.degrees(np.arctan2(pts[:, 1] - eye[1], pts[:, 0] - eye[0]))
    assert np.all(np.abs(ang) <= w.s.camera.hfov_deg / 2 + 1e-6)
    # looking away: no points
    assert frames(w, 1, 1)[0].obstacles == ()


@pytest.mark.parametrize("seed", range(3))
def test_batched_frames_equal_single_frames_and_the_ray_prefilter_is_exact(seed):
    rocks = ("[[obstacles]]\npolygon = [[2.0, 2.0], [4.0, 2.0], [4.0, 4.0], [3.0, 4.0], "
             "[3.0, 3.0], [2.0, 3.0]]\n[[obstacles]]\ncircle = { center = [-3.0, 1.0], "
             "radius = 0.7 }\n[world]\narena = [[-12.0, -12.0], [12.0, 12.0]]\n")
    s = scenario.loads(f"""
name = "batch"
seed = {seed}
[swarm]
count = 14
spawn = {{ area = [[-8.0, -8.0], [8.0, 8.0]], min_separation = 1.0 }}
{rocks}""")
    ks = list(range(14))
    single = World(s, "r")
    a = [single.cameras.take(k, 1, 0.0, 33.0) for k in ks]
    batch = World(s, "r")
    b = batch.cameras.take_many(ks, [1] * 14, 0.0, [33.0] * 14)
    assert a == b
    every = World(s, "r")
    every.cameras._rays_many = lambda ks, eyes=None: [every.cameras._ray_angles] * len(ks)
    c = every.cameras.take_many(ks, [1] * 14, 0.0, [33.0] * 14)
    assert [f.obstacles for f in c] == [f.obstacles for f in a]
    assert sum(len(f.obstacles) for f in a) > 0 and sum(len(f.neighbours) for f in a) > 0


def test_cached_ray_prefilter_stays_exact_while_hulls_move():
    rocks = ("[[obstacles]]\ncircle = { center = [9.0, 1.5], radius = 1.0 }\n"
             "[[obstacles]]\npolygon = [[14.0, -3.0], [16.0, -3.0], [15.0, -1.0]]\n"
             "[world]\narena = [[-30.0, -12.0], [30.0, 12.0]]\n")
    w = World(make([(0.0, 0.0, 0.0), (-2.0, 0.0, 0.0)], rocks, EXACT), "r")
    w.handle(1, "cmd", wire.encode(wire.Cmd(src=1, seq=1, t=0.0,
                                            action=wire.Go(distance_m=25.0, heading_deg=0.0))))
    cams, hits, frames_seen = w.cameras, 0, 0
    while w.t < 60.0:
        w.step()
        for k in (0, 1):
            err = 0.0
            fast = cams._obstacles(k, err, cams._rays_many([k])[0])
            full = cams._obstacles(k, err, cams._ray_angles)
            assert fast == full, (w.t, k)
            hits += len(full)
            frames_seen += 1
    assert hits > 50 and frames_seen == 2 * w.steps


def test_detection_probability_falls_linearly_beyond_falloff_start():
    # observer at the origin looking along +x; targets at 4 m (certain) and 6 m
    pos = [(0.0, 0.0, 0.0), (4.0 + 0.275, 1.0, 90.0), (6.0 + 0.275, -1.0, 90.0)]
    w = World(make(pos, "", EXACT), "r")
    cam = w.s.camera
    d6 = float(np.linalg.norm(w.physics.pos[2] - w.physics.pos[0] - [0.275, 0.0]))  # from the eye
    start = cam.falloff_start * cam.range_m
    expect = 1.0 - (d6 - start) / (cam.range_m - start) * (1.0 - cam.p_at_range)
    fr = frames(w, 0, 3000)
    seen_near = sum(any(d.id == 2 for d in f.neighbours) for f in fr) / len(fr)
    seen_far = sum(any(d.id == 3 for d in f.neighbours) for f in fr) / len(fr)
    assert seen_near == 1.0
    assert abs(seen_far - expect) < 0.03 and expect < 0.8


def test_a_frame_at_n200_queries_pymunk_only_for_nearby_hulls():
    half = math.sqrt(20.0 * 200) / 2
    s = scenario.loads(f"""
name = "big"
seed = 2
[swarm]
count = 200
spawn = {{ area = [[{-half}, {-half}], [{half}, {half}]], min_separation = 1.5 }}
""")
    w = World(s, "r")
    space = w.physics.space
    calls = []

    class Counting:
        def __getattr__(self, name):
            return getattr(space, name)

        def segment_query_first(self, *a):
            calls.append(a)
            return space.segment_query_first(*a)

    w.physics.space = Counting()
    ks = list(range(200))
    frames_ = w.cameras.take_many(ks, [0] * 200, 0.0, [0.0] * 200)
    pos = w.physics.pos
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
    near = int(((d <= s.camera.range_m + 1.0) & (d > 0)).sum())
    rays = sum(len(f.obstacles) for f in frames_)   # no rocks: only walls could be hit
    assert rays == 0
    assert 0 < len(calls) <= near / 2        # far fewer than the ~N^2 = 40000 pairs
    assert sum(len(f.neighbours) for f in frames_ if f.ok) > 100
