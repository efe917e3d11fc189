"""The rendered camera (camera.mode = "rendered"): detection accuracy against range, the
visibility range and occlusion, agreement with the geometric camera, field of view,
determinism, and the camera video.

Oracles are the scene's truth (hull poses) and plain trigonometry, never the renderer's
own geometry.
"""

import math
import subprocess
import sys

import cv2
import numpy as np
import pytest

from shoal import scenario
from shoal.world.camera_rendered import RenderedCameras
from shoal.world.camera_video import CameraVideo
from shoal.world.sim import World

QUIET = ["camera.dropout=0.0", "noise.compass_deg=0.0"]
RENDERED = ["camera.mode=rendered", *QUIET]


def make(positions, extra="", sets=(), seed=0):
    rows = ", ".join(f"[{x}, {y}, {h}]" for x, y, h in positions)
    return scenario.loads(f"""
name = "rcam"
seed = {seed}
[swarm]
count = {len(positions)}
positions = [{rows}]
{extra}
""", list(sets))


def take(w, k, n, seq0=0):
    return [w.cameras.take(k, seq0 + i, w.t, w.compass.read(k, w.physics.angle[k]))
            for i in range(n)]


def rel_truth(w, k, j):
    """Range and bearing (deg, from the heading) of hull j's centre from hull k's centre."""
    d = w.physics.pos[j] - w.physics.pos[k]
    b = math.atan2(d[1], d[0]) - w.physics.angle[k]
    return float(np.hypot(*d)), math.degrees(math.atan2(math.sin(b), math.cos(b)))


def measured(det, heading_deg):
    b = math.atan2(det.y, det.x) - math.radians(heading_deg)
    return math.hypot(det.x, det.y), math.degrees(math.atan2(math.sin(b), math.cos(b)))


def range_bound(r):
    """Allowed |range error| (m) of a rendered detection: grows with range (docs/camera.md)."""
    return 0.04 + 0.008 * r * r


BEARING_BOUND_DEG = 3.0


def test_marker_at_known_range_and_bearing_is_detected_within_a_bound_growing_with_range():
    rng = np.random.default_rng(7)
    errors = {}
    for r in (1.5, 3.0, 4.5, 6.0):
        for b in (-18.0, 0.0, 18.0):
            for yaw in rng.uniform(0, 360, 2):
                x = 0.275 + r * math.cos(math.radians(b))    # r from the camera on the bow
                y = r * math.sin(math.radians(b))
                w = World(make([(0.0, 0.0, 0.0), (x, y, yaw)], sets=RENDERED), "r")
                d_true, b_true = rel_truth(w, 0, 1)
                for f in take(w, 0, 3):
                    assert f.ok and [d.id for d in f.neighbours] == [2], (r, b, yaw)
                    d_m, b_m = measured(f.neighbours[0], f.heading_deg)
                    assert abs(d_m - d_true) <= range_bound(d_true), (r, b, yaw, d_m, d_true)
                    assert abs(b_m - b_true) <= BEARING_BOUND_DEG, (r, b, yaw, b_m, b_true)
                    errors.setdefault(r, []).append(abs(d_m - d_true))
    near, far = np.mean(errors[1.5]), np.mean(errors[6.0])
    assert far > near   # the error really grows with range (the detector's, not a model's)


def test_marker_beyond_the_visibility_range_is_not_detected():
    # vehicle 3 keeps the camera graph connected (Assumption 1) without being in view
    far = World(make([(0.0, 0.0, 0.0), (7.8, 0.0, 180.0), (3.9, -4.0, 0.0)], sets=RENDERED),
                "r")
    near = World(make([(0.0, 0.0, 0.0), (5.0, 0.0, 180.0), (2.5, -4.0, 0.0)], sets=RENDERED),
                 "r")
    assert all(f.ok and not f.neighbours for f in take(far, 0, 10))
    assert all([d.id for d in f.neighbours] == [2] for f in take(near, 0, 10))
    # with a longer camera range (visibility grows with it) the same 7.8 m is in sight
    longer = World(make([(0.0, 0.0, 0.0), (7.8, 0.0, 180.0), (3.9, -4.0, 0.0)],
                        sets=[*RENDERED, "camera.range_m=12.0"]), "r")
    assert sum(bool(f.neighbours) for f in take(longer, 0, 10)) >= 8


def test_marker_behind_a_rock_or_a_hull_is_not_detected():
    rock = "[[obstacles]]\ncircle = { center = [2.5, 0.0], radius = 0.6 }\n"
    pos = [(0.0, 0.0, 0.0), (4.5, 0.0, 180.0), (2.5, 3.0, 90.0)]
    hidden = World(make(pos, rock, RENDERED), "r")
    assert all(f.ok and 2 not in {d.id for d in f.neighbours} for f in take(hidden, 0, 15))
    clear = World(make(pos, "", RENDERED), "r")
    assert all(2 in {d.id for d in f.neighbours} for f in take(clear, 0, 15))
    # a hull in between hides the one behind it and is itself seen
    four = World(make([*pos, (2.3, 0.0, 90.0)], "", RENDERED), "r")
    assert all({d.id for d in f.neighbours} == {4} for f in take(four, 0, 15))


def random_scene(seed, mode, n=10, size=6.0):
    rng = np.random.default_rng(seed)
    rocks = "".join(
        f"[[obstacles]]\ncircle = {{ center = [{x:.3f}, {y:.3f}], radius = {r:.3f} }}\n"
        for x, y, r in zip(rng.uniform(-size, size, 2), rng.uniform(-size, size, 2),
                           rng.uniform(0.3, 0.7, 2), strict=True))
    s = scenario.loads(f"""
name = "scene"
seed = {seed}
[swarm]
count = {n}
spawn = {{ area = [[-{size}, -{size}], [{size}, {size}]], min_separation = 1.2 }}
{rocks}
""", [f"camera.mode={mode}", *QUIET, "camera.falloff_start=1.0", "camera.p_at_range=1.0"])
    return World(s, "r")


def per_pair_means(w, frames_per_camera):
    """(observer id, target id) -> (detection rate, mean x, mean y) over the frames."""
    sums: dict = {}
    for k in range(w.physics.n):
        for f in take(w, k, frames_per_camera):
            for d in f.neighbours:
                e = sums.setdefault((w.physics.ids[k], d.id), [0, 0.0, 0.0])
                e[0] += 1
                e[1] += d.x
                e[2] += d.y
    return {p: (c / frames_per_camera, x / c, y / c) for p, (c, x, y) in sums.items()}


@pytest.mark.parametrize("seed", [3, 11, 12])
def test_rendered_and_geometric_detections_agree_in_the_mean(seed):
    geo, ren = random_scene(seed, "geometric"), random_scene(seed, "rendered")
    assert np.array_equal(geo.physics.pos, ren.physics.pos)      # the same scene
    g, r = per_pair_means(geo, 30), per_pair_means(ren, 12)
    # every pair the rendered camera sees is one the geometric camera sees (no ghosts), or
    # one whose centre is just beyond the range while its near side is within it ...
    ids = geo.physics.ids
    for a, b in set(r) - set(g):
        optical = eye_range(geo, a, b)
        assert geo.s.camera.range_m < optical <= geo.s.camera.range_m + 0.36, (a, b, optical)
    # ... and it sees nearly all the geometric ones that are well inside the image and range
    inner = []
    for (a, b) in g:
        d, brg = rel_truth(geo, ids.index(a), ids.index(b))
        if d < 5.5 and abs(brg) < 20.0:
            inner.append((a, b))
    assert inner, "scene without any clear pair"
    assert sum(p in r and r[p][0] >= 0.75 for p in inner) >= 0.9 * len(inner)
    for p in set(r) & set(g):
        dist = math.hypot(g[p][1], g[p][2])
        gap = math.hypot(r[p][1] - g[p][1], r[p][2] - g[p][2])
        # the means agree within the geometric noise's mean over 30 draws (+-0.35 m uniform:
        # sd of the mean 0.04 m) and the detector's small range bias (docs/camera.md)
        assert gap <= 0.1 + 0.02 * dist, (p, g[p], r[p])


def eye_range(w, a, b):
    """Range from vehicle a's camera (middle of the bow) to vehicle b's centre."""
    ph = w.physics
    k, j = ph.ids.index(a), ph.ids.index(b)
    th = ph.angle[k]
    eye = ph.pos[k] + ph.half[0] * np.array([math.cos(th), math.sin(th)])
    return float(np.hypot(*(ph.pos[j] - eye)))


def fov_corners_in_view(w, k, j):
    """Is any corner of hull j within the horizontal field of view of camera k's eye?"""
    ph, half = w.physics, w.s.camera.hfov_deg / 2
    th = ph.angle[k]
    eye = ph.pos[k] + ph.half[0] * np.array([math.cos(th), math.sin(th)])
    c, s = math.cos(ph.angle[j]), math.sin(ph.angle[j])
    hx, hy = ph.half
    for lx, ly in ((hx, hy), (hx, -hy), (-hx, hy), (-hx, -hy)):
        p = ph.pos[j] + (c * lx - s * ly, s * lx + c * ly) - eye
        b = math.degrees(math.atan2(p[1], p[0]) - th)
        if abs((b + 180) % 360 - 180) <= half:
            return True
    return False


@pytest.mark.parametrize("seed", [1, 2, 5])
def test_rendered_camera_never_reports_a_vehicle_outside_its_field_of_view(seed):
    w = random_scene(seed, "rendered", n=14, size=6.5)
    ids, seen = w.physics.ids, 0
    for k in range(w.physics.n):
        for f in take(w, k, 2):
            for d in f.neighbours:
                j = ids.index(d.id)
                assert fov_corners_in_view(w, k, j), (ids[k], d.id)
                assert rel_truth(w, k, j)[0] <= w.s.camera.range_m + 0.9
                seen += 1
    assert seen > 0 and w.cameras.detector_misreads == 0


def test_rendered_frames_are_deterministic_and_keep_dropout_blackout_and_the_message():
    pos = [(0.0, 0.0, 0.0), (3.0, 0.5, 200.0), (2.0, -3.0, 90.0)]
    sets = ["camera.mode=rendered", "camera.dropout=0.3"]
    a, b = World(make(pos, sets=sets, seed=4), "r"), World(make(pos, sets=sets, seed=4), "r")
    assert isinstance(a.cameras, RenderedCameras)
    fa, fb = take(a, 0, 30), take(b, 0, 30)
    assert fa == fb
    dropped = sum(not f.ok for f in fa)
    assert 2 <= dropped <= 18 and all(not f.neighbours for f in fa if not f.ok)
    assert any(f.ok and f.neighbours for f in fa)
    b.apply_fault({"kind": "blackout", "vehicle": 1, "duration_s": 100.0})
    assert not any(f.ok for f in take(b, 0, 5, seq0=100))
    rep = a.report()["camera"]
    assert rep["frames"] == 30 and rep["ok"] == 30 - dropped
    assert rep["detections"] == sum(len(f.neighbours) for f in fa)
    assert rep["ghost_ids"] == 0 and rep["detector_misreads"] == 0


def scan_world(mode, video_path=None):
    w = World(make([(0.0, 0.0, 0.0), (3.0, 0.5, 200.0), (-2.0, 2.5, 0.0)],
                   sets=[f"camera.mode={mode}", "camera.width_px=320", "camera.height_px=240"]),
              "r")
    video = CameraVideo(w, 1, video_path) if video_path else None
    for i in range(6):
        assert w.cameras.request(0, i)
    frames = []
    for _ in range(40):
        frames += [m.frame for _, m in w.step() if getattr(m, "frame", None) is not None]
    return frames, (video.close() if video else None)


@pytest.mark.parametrize("mode", ["geometric", "rendered"])
def test_camera_video_has_one_frame_per_camera_frame_and_does_not_change_the_run(tmp_path, mode):
    plain, _ = scan_world(mode)
    path = tmp_path / f"camera-{mode}.mp4"
    filmed, info = scan_world(mode, path)
    assert filmed == plain and len(plain) == 6
    assert info["frames"] == 6 and info["dropped"] == sum(not f.ok for f in plain)
    cap = cv2.VideoCapture(str(path))
    n, shape = 0, None
    while True:
        ok, img = cap.read()
        if not ok:
            break
        n, shape = n + 1, img.shape
    cap.release()
    assert n == 6 and shape == (240, 320, 3)


def test_world_process_refuses_a_camera_video_without_out_or_of_an_unknown_vehicle(tmp_path):
    cli = (sys.executable, "-m", "shoal.launch.cli", "world", "--scenario", "paper-blender-6",
           "--run", "r")
    r = subprocess.run([*cli, "--camera-video", "2"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "needs --out" in r.stderr
    r = subprocess.run([*cli, "--camera-video", "7", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "no such vehicle" in r.stderr
