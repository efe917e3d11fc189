"""``replay.mp4``: the recorded ground truth as a video (OpenCV ``VideoWriter``, mp4v).

A top view at a fixed scale: obstacles (blue), destinations (black rings), the TOLC legs
(thin red), each hull as an oriented triangle coloured by its phase at that time, with its
id, and the sim time.  Frames are sampled from the truth tracks at ``speed`` x real time
(chosen so the video lasts at most ``max_s`` seconds by default).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from shoal.launch.analysis.state import RunState

PHASE_BGR = {"scan": (200, 120, 0), "share": (200, 0, 200), "plan": (0, 160, 255),
             "transit": (40, 40, 220), "adwcc": (0, 170, 0), "consensus": (0, 170, 0),
             "arrived": (30, 30, 30), "lost": (150, 150, 150)}


class _View:
    """World (m) -> pixel transform fitting the given points with a margin."""

    def __init__(self, pts: np.ndarray, size: int, margin_m: float = 2.0):
        lo, hi = pts.min(0) - margin_m, pts.max(0) + margin_m
        self.lo, self.size = lo, size
        self.scale = (size - 1) / float(max(hi - lo))

    def px(self, xy) -> tuple[int, int]:
        x, y = (np.asarray(xy, float) - self.lo) * self.scale
        return int(round(x)), int(round(self.size - 1 - y))


def _phase_at(state: RunState, vid: int, t: float) -> str:
    log = state.vehicles.get(vid)
    if log is None:
        return ""
    phase = ""
    for t0, p, _ in log.timeline:
        if t0 > t:
            break
        phase = p
    return phase


def _background(summary: dict, view: _View, size: int) -> np.ndarray:
    img = np.full((size, size, 3), 255, np.uint8)
    for ob in summary.get("scenario", {}).get("obstacles", []):
        if ob.get("circle"):
            c = ob["circle"]
            cv2.circle(img, view.px(c["center"]), max(1, int(c["radius"] * view.scale)),
                       (200, 120, 40), -1, cv2.LINE_AA)
        elif ob.get("polygon"):
            poly = np.array([view.px(p) for p in ob["polygon"]], np.int32)
            cv2.fillPoly(img, [poly], (200, 120, 40), cv2.LINE_AA)
    for v in summary.get("vehicles", []):
        if v.get("slot") is not None:
            if v.get("start") is not None:
                cv2.line(img, view.px(v["start"][:2]), view.px(v["slot"]), (180, 180, 255), 1,
                         cv2.LINE_AA)
            cv2.circle(img, view.px(v["slot"]), 8, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def _hull(img, view: _View, x, y, h_deg, color, label: str) -> None:
    a = np.radians(h_deg)
    fwd, left = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    c = np.array([x, y])
    tri = [c + 0.4 * fwd, c - 0.3 * fwd + 0.25 * left, c - 0.3 * fwd - 0.25 * left]
    cv2.fillPoly(img, [np.array([view.px(p) for p in tri], np.int32)], color, cv2.LINE_AA)
    px, py = view.px(c)
    cv2.putText(img, label, (px + 6, py - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, color, 1,
                cv2.LINE_AA)


def write(path: Path, summary: dict, state: RunState, fps: int = 25, size: int = 720,
          speed: float | None = None, max_s: float = 60.0) -> Path:
    """Write the replay video; returns its path.  Raises ValueError without truth."""
    tracks = {vid: state.track_array(vid) for vid in state.tracks}
    tracks = {k: v for k, v in tracks.items() if len(v)}
    if not tracks:
        raise ValueError("the recording holds no ground truth")
    pts = np.vstack([tr[:, 1:3] for tr in tracks.values()]
                    + [np.array([v["slot"]]) for v in summary.get("vehicles", [])
                       if v.get("slot") is not None])
    view = _View(pts, size)
    t0 = min(tr[0, 0] for tr in tracks.values())
    t1 = max(tr[-1, 0] for tr in tracks.values())
    speed = speed or max(1.0, (t1 - t0) / max_s)
    times = np.arange(t0, t1 + 1e-9, speed / fps)
    bg = _background(summary, view, size)
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (size, size))
    if not out.isOpened():
        raise ValueError(f"cannot open a video writer for {path}")
    try:
        for t in times:
            img = bg.copy()
            for vid, tr in tracks.items():
                i = max(0, int(np.searchsorted(tr[:, 0], t, side="right")) - 1)
                color = PHASE_BGR.get(_phase_at(state, vid, t), (60, 60, 60))
                _hull(img, view, tr[i, 1], tr[i, 2], tr[i, 3], color, str(vid))
            cv2.putText(img, f"t = {t:7.1f} s  ({speed:.0f}x)", (10, 24),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
            out.write(img)
    finally:
        out.release()
    return Path(path)
