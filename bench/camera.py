"""Benchmark of the rendered camera: frames per second, accuracy against range, the sim-time
cost of a scan, and paper-blender-6 runs in both camera modes.

    /work/venv/bin/python bench/camera.py [--frames 240] [--trials 40] [--world 6 21]
                                          [--runs 1 2 3]

* **fps** (one core: ``cv2.setNumThreads(1)``): camera 1 of the paper-blender-6 scene,
  spun through the 24 headings of a scan (its neighbours and a rock come into view), at
  320x240 and 640x480: a whole image rendered, ArUco + IPPE pose on a whole image, the
  rendered frame as ``RenderedCameras.take`` serves it (only frames with a hull in the
  picture are drawn, only the hulls' crop finished and searched), and the geometric
  camera's frame for scale.
* **accuracy**: one target hull at a known range from the camera, bearing uniform in
  +-23 deg, heading uniform; detection rate, range error (mean, sd, max |.|) and max
  |bearing error| per range, beside the geometric model's detection probability.
* **scan**: a vehicle driven through the Cmd protocol (24 x TurnTo, wait done, Frame, wait
  for the frame) in the World, both modes: the sim seconds of the scan (the same: latency
  is simulated) and the wall seconds it took.
* **world** (``--world N ...``): the World flat out with bench/world.py's scripted vehicles
  (a 24-frame scan every 10 s each), both modes: achieved real-time factor.
* **runs** (``--runs SEED ...``): ``shoal run paper-blender-6`` in geometric and rendered
  mode per seed: converged, Table-1 maxima, t_cvg, achieved rtf.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import cv2
import msgspec
import numpy as np

from shoal import scenario, wire
from shoal.launch.inputs.scenarios import load as load_scenario
from shoal.world.camera import detection_probability
from shoal.world.camera_rendered import Scene
from shoal.world.sim import World

SIZES = ((320, 240), (640, 480))


def blender(sets=()):
    s, _ = load_scenario("paper-blender-6", list(sets), None, None)
    return s


# ------------------------------------------------------------------ fps
def fps(frames: int) -> None:
    print(f"frames per second, one core, camera 1 of paper-blender-6 spun through a scan "
          f"({frames} frames each)")
    print(f"{'size':>9} {'render':>9} {'detect':>9} {'rendered':>9} {'geometric':>10}"
          f" {'markers/frame':>14}")
    for w_px, h_px in SIZES:
        size = [f"camera.width_px={w_px}", f"camera.height_px={h_px}", "camera.dropout=0.0"]
        w = World(blender(["camera.mode=rendered", *size]), "b")
        g = World(blender(size), "b")
        scene, rng = w.cameras.scene, np.random.default_rng(0)
        headings = np.radians(np.arange(frames) * 15.0 % 360)
        imgs, t_render = [], 0.0
        for th in headings:
            w.physics.angle[0] = th
            t0 = time.perf_counter()
            imgs.append(scene.image(0, rng))
            t_render += time.perf_counter() - t0
        t0 = time.perf_counter()
        marks = sum(len(scene.detector.detect(img)) for img in imgs)
        t_detect = time.perf_counter() - t0
        t_take = _take_time(w, headings)
        t_geo = _take_time(g, headings)
        n = len(headings)
        print(f"{w_px:>4}x{h_px:<4} {n / t_render:9.0f} {n / t_detect:9.0f} {n / t_take:9.0f}"
              f" {n / t_geo:10.0f} {marks / n:14.2f}")


def _take_time(w, headings) -> float:
    t0 = time.perf_counter()
    for i, th in enumerate(headings):
        w.physics.angle[0] = th
        w.cameras.take(0, i, 0.0, math.degrees(th))
    return time.perf_counter() - t0


# ------------------------------------------------------------------ accuracy
def accuracy(trials: int, seed: int = 0) -> None:
    ranges = (1.0, 2.0, 3.0, 4.0, 5.0, 5.5, 6.0, 6.5, 6.9)
    cam = scenario.Camera()
    print(f"\naccuracy against range (camera-to-target-centre m), {trials} trials each; "
          f"range_m = {cam.range_m} m, geometric p = its detection probability")
    print(f"{'size':>9} {'range':>6} {'p geo':>6} {'p det':>6} {'bias m':>7} {'sd m':>6}"
          f" {'max|e| m':>8} {'max|b| deg':>10}")
    for w_px, h_px in SIZES:
        s = scenario.loads('name = "acc"\nseed = 0\n[swarm]\ncount = 2\n'
                           'positions = [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]]\n',
                           [f"camera.width_px={w_px}", f"camera.height_px={h_px}"])
        ph = SimpleNamespace(pos=np.zeros((2, 2)), angle=np.zeros(2), half=(0.275, 0.225),
                             ids=[1, 2])
        scene, rng = Scene(s, ph), np.random.default_rng(seed)
        for r in ranges:
            er, eb = [], []
            for _ in range(trials):
                b = rng.uniform(-0.4, 0.4)
                ph.pos[1] = (0.275 + r * math.cos(b), r * math.sin(b))
                ph.angle[1] = rng.uniform(0, 2 * math.pi)
                got = [x for x in scene.sight(0, rng)[0] if x.id == 2]
                if got:
                    x = max(got, key=lambda q: q.side_px)
                    er.append(math.hypot(x.fwd, x.left) - math.hypot(*ph.pos[1]))
                    eb.append(math.degrees(math.atan2(x.left, x.fwd)
                                           - math.atan2(ph.pos[1][1], ph.pos[1][0])))
            p = float(detection_probability(r, s.camera))
            if er:
                e, a = np.array(er), np.abs(eb)
                print(f"{w_px:>4}x{h_px:<4} {r:6.1f} {p:6.2f} {len(er) / trials:6.2f}"
                      f" {e.mean():+7.3f} {e.std():6.3f} {np.abs(e).max():8.3f} {a.max():10.2f}")
            else:
                print(f"{w_px:>4}x{h_px:<4} {r:6.1f} {p:6.2f} {0.0:6.2f} {'-':>7} {'-':>6}"
                      f" {'-':>8} {'-':>10}")


# ------------------------------------------------------------------ scan
def scan(mode: str) -> tuple[float, float, int]:
    """Vehicle 1 of paper-blender-6 scans through the Cmd protocol: sim s, wall s, frames."""
    w = World(blender([f"camera.mode={mode}"]), "b")
    seq, frames, t0_sim = 0, 0, None
    wall0 = time.perf_counter()
    for i in range(24):
        for action in (wire.TurnTo(heading_deg=15.0 * i), wire.Frame()):
            seq += 1
            w.handle(1, "cmd", wire.encode(wire.Cmd(src=1, seq=seq, t=w.t, action=action)))
            t0_sim = w.t if t0_sim is None else t0_sim
            while not _answered(w.step(), seq, action):
                pass
        frames += 1
    return w.t - t0_sim, time.perf_counter() - wall0, frames


def _answered(out, seq: int, action) -> bool:
    for _, m in out:
        if isinstance(m, wire.Sense) and m.dst == 1:
            if isinstance(action, wire.Frame) and m.frame is not None and m.frame.seq == seq:
                return True
            ap = m.autopilot
            if isinstance(action, wire.TurnTo) and ap and ap.seq == seq and ap.state == "done":
                return True
    return False


# ------------------------------------------------------------------ world
def world_rtf(sizes, sim_s: float) -> None:
    spec = importlib.util.spec_from_file_location("bench_world", Path(__file__).with_name(
        "world.py"))
    bw = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bw)
    print(f"\nthe World flat out, bench/world.py's scripted vehicles (24-frame scan every 10 s "
          f"each), {sim_s:g} sim s")
    print(f"{'N':>4} {'mode':>9} {'rtf':>8} {'frames':>7} {'detect':>7}")
    for n in sizes:
        for mode in ("geometric", "rendered"):
            s = bw.make(n)
            s = msgspec.structs.replace(s, camera=msgspec.structs.replace(s.camera, mode=mode))
            w = World(s, "bench")
            script = bw.Script(n, w.s.world.dt)
            wall = 0.0
            while w.t < sim_s - 1e-9:
                inputs = script.inputs(w.t, np.degrees(w.physics.angle))
                t0 = time.perf_counter()
                for vid, kind, data in inputs:
                    w.handle(vid, kind, data)
                w.step()
                wall += time.perf_counter() - t0
            cam = w.report()["camera"]
            print(f"{n:>4} {mode:>9} {w.t / wall:7.1f}x {cam['frames']:>7} "
                  f"{cam['detections']:>7}")


# ------------------------------------------------------------------ runs
def runs(seeds) -> None:
    print("\npaper-blender-6, shoal run (rtf 20), per seed and camera mode")
    print(f"{'seed':>4} {'mode':>9} {'exit':>4} {'conv':>5} {'max d err':>9} {'max phi err':>11}"
          f" {'t_cvg s':>8} {'rtf':>6} {'frames':>6} {'det/frame':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            for mode in ("geometric", "rendered"):
                out = Path(tmp) / f"{mode}-{seed}"
                r = subprocess.run([sys.executable, "-m", "shoal.launch.cli", "run",
                                    "paper-blender-6", "--seed", str(seed), "--out", str(out),
                                    "--set", f"camera.mode={mode}", "--progress", "never"],
                                   capture_output=True, text=True, timeout=1800)
                try:
                    s = json.loads((out / "summary.json").read_text())
                    cam = json.loads((out / "world.json").read_text())["camera"]
                except (OSError, json.JSONDecodeError, KeyError):
                    print(f"{seed:>4} {mode:>9} {r.returncode:>4}  no summary: {r.stderr[-200:]}")
                    continue
                m = s.get("metrics", {})
                print(f"{seed:>4} {mode:>9} {r.returncode:>4} {str(s.get('converged')):>5}"
                      f" {_pct(m.get('max_rel_distance_error')):>9}"
                      f" {_pct(m.get('max_rel_angle_error')):>11}"
                      f" {_num(s.get('t_cvg_s')):>8} {_num(_rtf(s)):>6}"
                      f" {cam['frames']:>6} {cam['detections'] / max(1, cam['ok']):9.2f}")


def _rtf(s):
    for key in ("rtf_achieved", "world_rtf"):
        if key in s:
            return s[key]
    return (s.get("world") or {}).get("rtf_achieved")


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def _num(x) -> str:
    return "-" if x is None else f"{x:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=240)
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--world", type=int, nargs="*", default=[], metavar="N")
    ap.add_argument("--world-sim-s", type=float, default=60.0)
    ap.add_argument("--runs", type=int, nargs="*", default=[], metavar="SEED")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    print(f"load average {os.getloadavg()[0]:.2f} (2 cores shared)")
    fps(args.frames)
    accuracy(args.trials)
    print("\n24-frame scan of vehicle 1 through the Cmd protocol (TurnTo, done, Frame, frame)")
    print(f"{'mode':>9} {'sim s':>7} {'wall s':>7} {'frames':>6}")
    for mode in ("geometric", "rendered"):
        sim_s, wall_s, n = scan(mode)
        print(f"{mode:>9} {sim_s:7.2f} {wall_s:7.3f} {n:>6}")
    if args.world:
        world_rtf(args.world, args.world_sim_s)
    if args.runs:
        runs(args.runs)


if __name__ == "__main__":
    main()
