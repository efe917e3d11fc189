"""``DIR/camera-ID.mp4``: one vehicle's camera frames as a video, written by the world.

``shoal run --camera-video ID`` passes ``--camera-video ID`` to ``shoal world``, which
attaches a :class:`CameraVideo` to its ``World`` (the world is the process that renders).
Every frame that vehicle's camera takes becomes one video frame (``cv2.VideoWriter``,
``mp4v``, at ``1 / frame_interval_s`` frames per second, i.e. the camera's own top rate, so
a scan plays at about sim speed; transits, where no frame is taken, are skipped):

* ``camera.mode = "rendered"``: the frame the camera rendered, with the very pixels the
  detector searched (the crop around the hulls) pasted in and the detected markers outlined
  and labelled; the rest of the frame is finished with the video's own stream
  ("camera-video", id), so filming a vehicle never changes its camera's draws;
* ``camera.mode = "geometric"``: the scene is rendered for the video only (the same own
  stream, so the run is bit for bit the run without video); the detections in the frame
  are still the geometric model's.

Over both: a box at each reported detection (the position the vehicle receives, projected
back into the image), and the vehicle id, sim time and compass heading.  A dropped frame
(dropout, blackout) is a dark frame saying so.  The grey image is tinted like water.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from shoal.rng import stream
from shoal.world.camera import HULL_HEIGHT_M
from shoal.world.camera_rendered import RenderedCameras, Scene

_LUT = np.stack([np.arange(256) * 0.95 + 12, np.arange(256) * 0.85 + 8,
                 np.arange(256) * 0.55], axis=-1).clip(0, 255).astype(np.uint8)[None]


def path_for(out_dir, vid: int) -> Path:
    return Path(out_dir) / f"camera-{int(vid)}.mp4"


class CameraVideo:
    """Writes vehicle ``vid``'s camera frames of ``world`` to ``path`` until :meth:`close`."""

    def __init__(self, world, vid: int, path):
        index = {int(v): k for k, v in enumerate(world.ids)}
        if int(vid) not in index:
            raise ValueError(f"--camera-video {vid}: no such vehicle (ids 1..{len(world.ids)})")
        self.vid, self.k, self.path = int(vid), index[int(vid)], Path(path)
        self.cams = world.cameras
        self.rendered = isinstance(self.cams, RenderedCameras)
        self._rng = stream(world.s.seed, "camera-video", self.vid)
        if self.rendered:
            self.cams.keep[self.k] = self._rng
            self.scene = self.cams.scene
        else:
            self.scene = Scene(world.s, world.physics)
        self._previous = self.cams.listener
        self.cams.listener = self.on_frame
        cfg = world.s.camera
        self.size = (cfg.width_px, cfg.height_px)
        self.fps = 1.0 / cfg.frame_interval_s if cfg.frame_interval_s > 0 else 5.0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"),
                                      self.fps, self.size)
        if not self.writer.isOpened():
            raise ValueError(f"cannot write {self.path} (OpenCV VideoWriter, mp4v)")
        self.frames = self.dropped = 0

    # ------------------------------------------------------------------ frames
    def on_frame(self, k: int, now: float, frame) -> None:
        if self._previous is not None:
            self._previous(k, now, frame)
        if k != self.k or self.writer is None:
            return
        if not frame.ok:
            bgr = np.full((self.size[1], self.size[0], 3), 20, dtype=np.uint8)
            self._text(bgr, now, frame, "no frame (dropout / blackout)")
            self.dropped += 1
        else:
            if self.rendered:
                grey, sightings = self.cams.last[k]
            else:
                grey, sightings = self.scene.image(k, self._rng), []
            bgr = cv2.LUT(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), _LUT)
            if sightings:
                cv2.aruco.drawDetectedMarkers(
                    bgr, [s.corners.reshape(1, 4, 2).astype(np.float32) for s in sightings],
                    np.array([[s.id] for s in sightings], dtype=np.int32), (0, 255, 0))
            self._boxes(bgr, frame)
            seen = " ".join(str(d.id) for d in frame.neighbours) or "-"
            self._text(bgr, now, frame, f"sees {seen}")
        self.writer.write(bgr)
        self.frames += 1

    def _boxes(self, bgr, frame) -> None:
        """A box where each reported detection lies, seen from the camera."""
        K, half = self.scene.renderer.K, self.scene.ph.half[0]
        a = math.radians(frame.heading_deg)
        for d in frame.neighbours:
            fwd = d.x * math.cos(a) + d.y * math.sin(a) - half      # from the eye
            left = -d.x * math.sin(a) + d.y * math.cos(a)
            if fwd <= 0.1:
                continue
            u = K[0, 2] - K[0, 0] * left / fwd
            h = K[1, 1] * HULL_HEIGHT_M / 2 / fwd
            p0 = (int(u - h), int(K[1, 2] - h))
            p1 = (int(u + h), int(K[1, 2] + h))
            cv2.rectangle(bgr, p0, p1, (0, 200, 255), 1)
            cv2.putText(bgr, str(d.id), (p0[0], p0[1] - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                        (0, 200, 255), 1, cv2.LINE_AA)

    def _text(self, bgr, now: float, frame, extra: str) -> None:
        scale = max(0.35, self.size[0] / 1280)
        line = f"vehicle {self.vid}  t {now:7.1f} s  compass {frame.heading_deg:5.1f}  {extra}"
        cv2.putText(bgr, line, (6, int(18 * scale / 0.5)), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    (255, 255, 255), 1, cv2.LINE_AA)

    def close(self) -> dict:
        """Finish the file; what was written (for world.json)."""
        if self.writer is not None:
            self.writer.release()
            self.writer = None
        self.cams.listener = self._previous
        return {"vehicle": self.vid, "path": str(self.path), "frames": self.frames,
                "dropped": self.dropped, "fps": self.fps,
                "mode": "rendered" if self.rendered else "geometric (rendered for the video)"}
