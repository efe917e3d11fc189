"""The geometric camera (``[camera] mode = "geometric"``): pinhole projection with OpenCV.

A ``Frame`` request is served at the hull's heading at the moment it is taken, no sooner
than ``frame_interval_s`` after the previous frame of that camera (an early request waits),
and delivered ``latency_s`` of sim time later.  For each frame:

1. Dropout: with probability ``dropout`` (or during a ``blackout`` fault) the frame is
   ``ok=False`` and empty.
2. Candidates are prefiltered with numpy by range and bearing (O(N), no pymunk), so a scan
   at N = 200 costs a handful of segment queries per frame, not N.
3. Each candidate's four hull corners are projected with ``cv2.projectPoints`` (intrinsics
   from ``hfov_deg``, ``width_px`` x ``height_px``, square pixels; camera at the middle of the
   observer's bow, looking along its heading; the world is planar, so points sit at the
   camera's height).  A hull is *in view* if a corner in front of the camera projects inside
   the image, its centre is within [``min_range_m``, ``range_m``] of the camera, and the line
   of sight from the camera to its centre is clear: ``space.segment_query_first`` ignoring the
   observer's own hull must hit the target first (rocks, walls and other hulls occlude).
4. Detection probability 1 up to ``falloff_start * range_m``, then linear to ``p_at_range``
   at ``range_m``.
5. Noise (``[noise] image``): ``paper`` — the paper's delta_img: range error uniform within
   +-img_frac * d_e and bearing error uniform within +-img_frac * phi_e (simulation section:
   "both within +-10 % of d_e and phi_e"); ``pixel`` — Gaussian pixel noise (``pixel_px``)
   on the projected centre column and on the top/bottom rows of the target's vertical extent
   (:data:`HULL_HEIGHT_M`), turned back into bearing (column) and range (apparent height,
   which does not depend on the target's unknown orientation).
6. Misread: with probability ``misread_p`` (scenario or fault) a detection's id is replaced
   by another id drawn uniformly from the swarm (never the true one, never the observer).

Output, in the vehicle's compass-aligned frame: ``Detection(id, x, y)`` = measured range
along (compass heading at the time of the frame + measured bearing), relative to the
observer's centre, and obstacle surface points from ``obstacle_rays`` rays spread across the
field of view up to ``range_m`` (``segment_query_first`` against rocks and walls only).  The
frame's ``heading_deg`` is that compass reading, so the compass error rotates every
detection of a frame consistently.
"""

import heapq
import math
from collections import deque

import cv2
import numpy as np
import pymunk

from shoal import wire
from shoal.scenario import Scenario

from .physics import CAT_ROCK, CAT_WALL, Physics

#: vertical extent of a hull used by the pixel noise model (m; CISCREA ~0.4 m, assumption)
HULL_HEIGHT_M = 0.4
_EPS_T = 1e-9


def intrinsics(hfov_deg: float, width_px: int, height_px: int) -> np.ndarray:
    """Pinhole camera matrix: fx = fy = (W / 2) / tan(hfov / 2), principal point at the centre."""
    f = 0.5 * width_px / math.tan(math.radians(hfov_deg) / 2)
    return np.array([[f, 0.0, width_px / 2], [0.0, f, height_px / 2], [0.0, 0.0, 1.0]])


def detection_probability(d: np.ndarray, cam) -> np.ndarray:
    """1 up to falloff_start * range, then linear to p_at_range at range (Camera params)."""
    start = cam.falloff_start * cam.range_m
    span = max(cam.range_m - start, 1e-12)
    frac = np.clip((np.asarray(d) - start) / span, 0.0, 1.0)
    return 1.0 - frac * (1.0 - cam.p_at_range)


class Cameras:
    """Every hull's camera. Index k is vehicle ``physics.ids[k]``."""

    def __init__(self, s: Scenario, physics: Physics, rngs):
        self.cfg = s.camera
        self.noise = s.noise
        self.d_e = s.pattern.d_e
        self.phi_e = math.radians(s.pattern.phi_e_deg)
        self.ph = physics
        self.rngs = list(rngs)
        n = physics.n
        self.K = intrinsics(self.cfg.hfov_deg, self.cfg.width_px, self.cfg.height_px)
        self.half_fov = math.radians(self.cfg.hfov_deg) / 2
        self.hull_r = math.hypot(*physics.half)
        self.pending: list[deque[int]] = [deque() for _ in range(n)]
        self.next_allowed = np.zeros(n)
        self.blackout_until = np.full(n, -1.0)
        self.misread_p = np.full(n, self.cfg.misread_p)
        self._in_flight: list[tuple[float, int, int, wire.CameraFrame]] = []
        self._order = 0
        self.frames_taken = 0
        self.frames_ok = 0
        self.detections = 0
        self.misreads = 0
        self._ray_angles = np.linspace(-self.half_fov, self.half_fov, self.cfg.obstacle_rays) \
            if self.cfg.obstacle_rays > 1 else np.zeros(1)
        self._static_filter = pymunk.ShapeFilter(mask=CAT_ROCK | CAT_WALL)
        self._own_filter = [pymunk.ShapeFilter(group=k + 1) for k in range(n)]
        corners = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=float)
        self._corners = corners * np.array(physics.half)

    # ------------------------------------------------------------------ requests
    def request(self, k: int, seq: int) -> None:
        self.pending[k].append(seq)

    def take_due(self, now: float, compass_read) -> None:
        """Take every frame allowed by ``now``; ``compass_read(k)`` is the compass (deg)."""
        for k in np.flatnonzero([bool(q) for q in self.pending]):
            if now + _EPS_T < self.next_allowed[k]:
                continue
            seq = self.pending[k].popleft()
            self.next_allowed[k] = now + self.cfg.frame_interval_s
            frame = self.take(int(k), seq, now, compass_read(int(k)))
            heapq.heappush(self._in_flight, (now + self.cfg.latency_s, self._order, int(k), frame))
            self._order += 1

    def ready(self, now: float) -> list[tuple[int, wire.CameraFrame]]:
        """Frames whose latency has passed by ``now``, in the order they were taken."""
        out = []
        while self._in_flight and self._in_flight[0][0] <= now + _EPS_T:
            _, _, k, frame = heapq.heappop(self._in_flight)
            out.append((k, frame))
        return out

    # ------------------------------------------------------------------ one frame
    def take(self, k: int, seq: int, now: float, compass_deg: float) -> wire.CameraFrame:
        self.frames_taken += 1
        rng = self.rngs[k]
        dropped = rng.random() < self.cfg.dropout
        if now < self.blackout_until[k] or dropped:
            return wire.CameraFrame(seq=seq, t_taken=now, heading_deg=compass_deg, ok=False)
        self.frames_ok += 1
        err = math.radians(compass_deg) - self.ph.angle[k]   # compass error of this frame
        neighbours = self._neighbours(k, rng, math.radians(compass_deg))
        self.detections += len(neighbours)
        return wire.CameraFrame(seq=seq, t_taken=now, heading_deg=compass_deg, ok=True,
                                neighbours=neighbours, obstacles=self._obstacles(k, err))

    def visible(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hull indices in view of camera k (noise-free), their ranges and bearings (rad,
        relative to the observer's heading, from the observer's centre)."""
        ph, cfg = self.ph, self.cfg
        th = ph.angle[k]
        c, s = math.cos(th), math.sin(th)
        cam = ph.pos[k] + ph.half[0] * np.array([c, s])
        rel = ph.pos - cam
        fwd = rel[:, 0] * c + rel[:, 1] * s
        left = -rel[:, 0] * s + rel[:, 1] * c
        dist = np.hypot(fwd, left)
        r = self.hull_r
        margin = np.arctan2(r, np.maximum(fwd, 1e-9))
        cand = (fwd > -r) & (dist >= cfg.min_range_m) & (dist <= cfg.range_m) & \
            (np.abs(np.arctan2(left, np.maximum(fwd, 1e-9))) <= self.half_fov + margin)
        cand[k] = False
        idx = np.flatnonzero(cand)
        if len(idx):
            idx = idx[self._in_image(idx, cam, c, s)]
        idx = np.array([j for j in idx if self._clear(k, j, cam)], dtype=np.intp)
        own = ph.pos[idx] - ph.pos[k]
        rng_c = np.hypot(own[:, 0], own[:, 1])
        bearing = np.arctan2(-own[:, 0] * s + own[:, 1] * c, own[:, 0] * c + own[:, 1] * s)
        return idx, rng_c, bearing

    def _in_image(self, idx, cam, c, s) -> np.ndarray:
        ph = self.ph
        ang = ph.angle[idx]
        ca, sa = np.cos(ang), np.sin(ang)
        lx, ly = self._corners[:, 0], self._corners[:, 1]
        wx = ph.pos[idx, 0:1] + ca[:, None] * lx - sa[:, None] * ly - cam[0]
        wy = ph.pos[idx, 1:2] + sa[:, None] * lx + ca[:, None] * ly - cam[1]
        z = wx * c + wy * s                        # depth along the optical axis
        x = wx * s - wy * c                        # right of the axis (image u grows)
        pts = np.stack([x, np.zeros_like(x), np.maximum(z, 1e-6)], axis=-1).reshape(-1, 1, 3)
        uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, None)
        uv = uv.reshape(len(idx), 4, 2)
        inside = (z > 1e-6) & (uv[..., 0] >= 0) & (uv[..., 0] < self.cfg.width_px) & \
            (uv[..., 1] >= 0) & (uv[..., 1] < self.cfg.height_px)
        return inside.any(axis=1)

    def _clear(self, k: int, j: int, cam) -> bool:
        target = tuple(self.ph.pos[j])
        hit = self.ph.space.segment_query_first(tuple(cam), target, 0.0, self._own_filter[k])
        return hit is None or hit.shape is self.ph.shapes[j]

    def _neighbours(self, k: int, rng, compass_rad: float) -> tuple[wire.Detection, ...]:
        idx, d, phi = self.visible(k)
        if not len(idx):
            return ()
        keep = rng.random(len(idx)) < detection_probability(d, self.cfg)
        idx, d, phi = idx[keep], d[keep], phi[keep]
        if self.noise.image == "paper":
            f = self.noise.img_frac
            d = d + rng.uniform(-f, f, len(d)) * self.d_e
            phi = phi + rng.uniform(-f, f, len(d)) * self.phi_e
        else:
            d, phi = self._pixel_measure(k, idx, rng)
        ids = [self.ph.ids[j] for j in idx]
        p = self.misread_p[k]
        if p > 0:
            for m in np.flatnonzero(rng.random(len(ids)) < p):
                others = [v for v in self.ph.ids if v not in (ids[m], self.ph.ids[k])]
                if others:
                    ids[m] = others[int(rng.integers(len(others)))]
                    self.misreads += 1
        a = compass_rad + phi
        x, y = d * np.cos(a), d * np.sin(a)
        return tuple(wire.Detection(id=int(i), x=float(px), y=float(py))
                     for i, px, py in zip(ids, x, y, strict=True))

    def _pixel_measure(self, k, idx, rng) -> tuple[np.ndarray, np.ndarray]:
        """Range and bearing (from the observer's centre) back from noisy pixels."""
        ph, K = self.ph, self.K
        th = ph.angle[k]
        c, s = math.cos(th), math.sin(th)
        rel = ph.pos[idx] - (ph.pos[k] + ph.half[0] * np.array([c, s]))
        z = rel[:, 0] * c + rel[:, 1] * s
        x = rel[:, 0] * s - rel[:, 1] * c
        h = HULL_HEIGHT_M / 2
        pts = np.stack([np.stack([x, np.full_like(x, -h), z], 1),
                        np.stack([x, np.full_like(x, h), z], 1)], 1).reshape(-1, 1, 3)
        uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, None)
        uv = uv.reshape(len(idx), 2, 2) + rng.normal(0.0, self.noise.pixel_px, (len(idx), 2, 2))
        u = uv[:, :, 0].mean(axis=1)
        height_px = np.maximum(uv[:, 1, 1] - uv[:, 0, 1], 0.5)
        depth = K[1, 1] * HULL_HEIGHT_M / height_px
        right = depth * (u - K[0, 2]) / K[0, 0]
        fwd = depth + ph.half[0]
        return np.hypot(fwd, right), np.arctan2(-right, fwd)

    def _obstacles(self, k: int, compass_err: float) -> tuple[tuple[float, float], ...]:
        ph, R = self.ph, self.cfg.range_m
        th = ph.angle[k]
        cam = ph.pos[k] + ph.half[0] * np.array([math.cos(th), math.sin(th)])
        bb = pymunk.BB(cam[0] - R, cam[1] - R, cam[0] + R, cam[1] + R)
        if not ph.space.bb_query(bb, self._static_filter):
            return ()
        out = []
        cx, cy = float(ph.pos[k, 0]), float(ph.pos[k, 1])
        ce, se = math.cos(compass_err), math.sin(compass_err)
        for a in th + self._ray_angles:
            end = (cam[0] + R * math.cos(a), cam[1] + R * math.sin(a))
            hit = ph.space.segment_query_first(tuple(cam), end, 0.0, self._static_filter)
            if hit is not None:
                dx, dy = hit.point.x - cx, hit.point.y - cy
                out.append((ce * dx - se * dy, se * dx + ce * dy))
        return tuple(out)
