"""``shoal report DIR`` re-renders a run directory; the video replays the recorded truth."""

import json
import subprocess
import sys

import cv2
import matplotlib.image as mpimg
import numpy as np
import pytest

from shoal import wire
from shoal.launch.analysis import recorder, report, video

SHOAL = (sys.executable, "-m", "shoal.launch.cli")


def make_run_dir(tmp_path, synthetic, obstacles=True):
    syn = synthetic()
    d = tmp_path / "run"
    d.mkdir()
    rec = recorder.Recorder(d / "run.mcap")
    for i, (k, m) in enumerate(syn.msgs):
        rec.record_sample(k, wire.encode(m), i)
    rec.close()
    vehicles = [{"id": v, "ord": syn.ord_of[v],
                 "parent_id": None, "slot": list(map(float, syn.slot_world[v])),
                 "start": list(syn.start[v]), "final": list(syn.final[v]), "distance_m": 1.0,
                 "hampered": v == 1, "escapes": 0} for v in syn.ids]
    scen = {"name": "synthetic", "obstacles": [
        {"circle": {"center": [0.0, 0.0], "radius": 0.7}, "polygon": None},
        {"circle": None, "polygon": [[3.0, 3.0], [4.0, 3.0], [3.5, 4.0]]}] if obstacles else []}
    summary = {"scenario": scen, "seed": 0, "controller": "hybrid", "assignment": "tolc",
               "run": "synthetic-1", "converged": True, "t_cvg_s": 78.0, "t_lb_s": 39.0,
               "vehicles": vehicles, "rtf_achieved": 19.5, "wall_s": 12.3,
               "metrics": {"max_rel_distance_error": 0.1234, "max_rel_angle_error": 0.25,
                           "hampered": 1, "escapes": 1, "distance_total_m": 30.0,
                           "distance_longest_m": 8.0}}
    (d / "summary.json").write_text(json.dumps(summary))
    return d, syn, summary


def test_table_has_the_paper_rows(synthetic, tmp_path):
    _, _, summary = make_run_dir(tmp_path, synthetic)
    text = report.table(summary)
    assert "12.34%" in text and "25.00%" in text
    assert "78.0 s" in text and "39.0 s" in text and "2.00" in text
    summary["converged"] = False
    assert "not converged" in report.table(summary)


def test_report_command_renders_png_from_run_dir(synthetic, tmp_path):
    d, syn, _ = make_run_dir(tmp_path, synthetic)
    r = subprocess.run([*SHOAL, "report", str(d)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "max |d_re - d_e| / d_e" in r.stdout and "12.34%" in r.stdout
    img = mpimg.imread(d / "trajectories.png")
    assert img.ndim == 3 and img.shape[0] > 400 and img.shape[1] > 400
    # not a blank canvas: drawn pixels (paths, rings, obstacles) are present
    assert (img[..., :3].std(axis=2) > 0.1).sum() > 500


def test_replay_recovers_phases_and_adwcc_portion(synthetic, tmp_path):
    d, syn, _ = make_run_dir(tmp_path, synthetic)
    st = report.replay(d / "run.mcap", "synthetic-1", syn.n)
    assert st.complete() is False  # no liveliness in a recording: completion is live-only
    assert [p for _, p, _ in st.vehicles[1].timeline] == ["scan", "share", "transit", "adwcc",
                                                           "arrived"]
    tr = st.track_array(1)
    mask = report._loop_masks(st, 1, tr[:, 0])
    assert mask.any() and (tr[mask, 0] >= 40.0).all() and (tr[mask, 0] <= syn.arrive_t[1]).all()
    assert not report._loop_masks(st, 2, tr[:, 0]).any()


def test_report_errors(tmp_path):
    r = subprocess.run([*SHOAL, "report", str(tmp_path)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "no summary.json" in r.stderr


def test_video_has_one_frame_per_time_step(synthetic, tmp_path):
    d, syn, summary = make_run_dir(tmp_path, synthetic)
    st = report.replay(d / "run.mcap", "synthetic-1", syn.n)
    path = video.write(d / "replay.mp4", summary, st, fps=10, size=240, speed=10.0)
    cap = cv2.VideoCapture(str(path))
    frames = []
    ok, img = cap.read()
    while ok:
        frames.append(img)
        ok, img = cap.read()
    cap.release()
    t = st.track_array(1)[:, 0]
    assert len(frames) == len(np.arange(t[0], t[-1] + 1e-9, 1.0))
    assert frames[0].shape == (240, 240, 3)
    assert not np.array_equal(frames[0], frames[-1])  # the hulls moved


def test_video_without_truth_is_an_error(tmp_path):
    from shoal.launch.analysis.state import RunState

    with pytest.raises(ValueError, match="no ground truth"):
        video.write(tmp_path / "x.mp4", {}, RunState("r", 1))
