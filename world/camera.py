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
4. Detection probability (of the camera-to-target range) 1 up to ``falloff_start *
   range_m``, then linear to ``p_at_range`` at ``range_m``.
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
#: frame requests a camera queues at most (a flood of Frame commands is refused beyond)
MAX_PENDING = 64
#: a camera's cached list of rocks / walls within reach is refreshed after its eye moved this far
STATIC_MARGIN = 1.0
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
        self._cos_half, self._sin_half = math.cos(self.half_fov), math.sin(self.half_fov)
        self.hull_r = math.hypot(*physics.half)
        self.pending: list[deque[int]] = [deque() for _ in range(n)]
        self._waiting: set[int] = set()
        self.next_allowed = np.zeros(n)
        self.blackout_until = np.full(n, -1.0)
        self.misread_p = np.full(n, self.cfg.misread_p)
        self._in_flight: list[tuple[float, int, int, wire.CameraFrame]] = []
        self._order = 0
        self.frames_taken = 0
        self.frames_ok = 0
        self.detections = 0
        self.misreads = 0
        #: called as listener(k, now, frame) for every frame taken (the camera video)
        self.listener = None
        self._ray_angles = np.linspace(-self.half_fov, self.half_fov, self.cfg.obstacle_rays) \
            if self.cfg.obstacle_rays > 1 else np.zeros(1)
        self._static_filter = pymunk.ShapeFilter(mask=CAT_ROCK | CAT_WALL)
        self._own_filter = [pymunk.ShapeFilter(group=k + 1) for k in range(n)]
        centres, radii = [], []
        for shape in physics.rocks:   # bounding circles of the rocks, for the ray prefilter
            if isinstance(shape, pymunk.Circle):
                centres.append(tuple(shape.offset))
                radii.append(shape.radius)
            else:
                v = np.array([tuple(p) for p in shape.get_vertices()])
                centre = v.mean(axis=0)
                centres.append(tuple(centre))
                radii.append(float(np.max(np.linalg.norm(v - centre, axis=1))))
        self._rock_c = np.array(centres, dtype=float).reshape(-1, 2)
        self._rock_r = np.array(radii, dtype=float)
        (ax0, ay0), (ax1, ay1) = s.world.arena
        self._arena = (ax0, ay0, ax1, ay1)
        self._static_ref = np.full((n, 2), np.inf)
        self._near_rocks: list[np.ndarray] = [np.empty(0, dtype=np.intp)] * n
        self._near_wall = [False] * n
        corners = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=float)
        self._corners = corners * np.array(physics.half)

    # ------------------------------------------------------------------ requests
    def request(self, k: int, seq: int) -> bool:
        """Queue a frame request; False (refused) when :data:`MAX_PENDING` are waiting."""
        if len(self.pending[k]) >= MAX_PENDING:
            return False
        self.pending[k].append(seq)
        self._waiting.add(k)
        return True

    def take_due(self, now: float, compass_read) -> None:
        """Take every frame allowed by ``now``; ``compass_read(k)`` is the compass (deg)."""
        ks = [k for k in sorted(self._waiting) if now + _EPS_T >= self.next_allowed[k]]
        if not ks:
            return
        seqs = []
        for k in ks:
            seqs.append(self.pending[k].popleft())
            if not self.pending[k]:
                self._waiting.discard(k)
            self.next_allowed[k] = now + self.cfg.frame_interval_s
        frames = self.take_many(ks, seqs, now, [compass_read(k) for k in ks])
        for k, frame in zip(ks, frames, strict=True):
            if self.listener is not None:
                self.listener(k, now, frame)
            heapq.heappush(self._in_flight, (now + self.cfg.latency_s, self._order, k, frame))
            self._order += 1

    def ready(self, now: float) -> list[tuple[int, wire.CameraFrame]]:
        """Frames whose latency has passed by ``now``, in the order they were taken."""
        out = []
        while self._in_flight and self._in_flight[0][0] <= now + _EPS_T:
            _, _, k, frame = heapq.heappop(self._in_flight)
            out.append((k, frame))
        return out

    # ------------------------------------------------------------------ frames
    def take(self, k: int, seq: int, now: float, compass_deg: float) -> wire.CameraFrame:
        """One frame of camera k now (``compass_deg``: the compass reading it is taken with)."""
        return self.take_many([k], [seq], now, [compass_deg])[0]

    def take_many(self, ks, seqs, now: float, compass_degs) -> list[wire.CameraFrame]:
        """Frames of several cameras at once: the geometry is computed in one numpy batch,
        then each frame draws from its own camera's stream (so batching never changes a
        camera's random sequence)."""
        ks = np.asarray(ks, dtype=np.intp)
        eyes = self._eyes(ks)
        views = self.visible_many(ks, eyes)
        rays = self._rays_many(ks, eyes)
        out = []
        for k, seq, compass_deg, view, ray in zip(ks, seqs, compass_degs, views, rays,
                                                  strict=True):
            self.frames_taken += 1
            rng = self.rngs[k]
            dropped = rng.random() < self.cfg.dropout
            if now < self.blackout_until[k] or dropped:
                out.append(wire.CameraFrame(seq=seq, t_taken=now, heading_deg=compass_deg,
                                            ok=False))
                continue
            self.frames_ok += 1
            compass = math.radians(compass_deg)
            neighbours = self._neighbours(k, rng, compass, *view)
            self.detections += len(neighbours)
            out.append(wire.CameraFrame(
                seq=seq, t_taken=now, heading_deg=compass_deg, ok=True, neighbours=neighbours,
                obstacles=self._obstacles(k, compass - self.ph.angle[k], ray)))
        return out

    def _eyes(self, ks: np.ndarray):
        th = self.ph.angle[ks]
        c, s = np.cos(th), np.sin(th)
        eyes = self.ph.pos[ks].copy()
        eyes[:, 0] += self.ph.half[0] * c
        eyes[:, 1] += self.ph.half[0] * s
        return th, c, s, eyes

    def visible(self, k: int):
        """Hull indices in view of camera k (noise-free), their ranges and bearings (rad,
        relative to the observer's heading, from the observer's centre) and their ranges
        from the camera."""
        return self.visible_many([k])[0]

    def visible_many(self, ks, eyes=None) -> list[tuple[np.ndarray, ...]]:
        ph, cfg = self.ph, self.cfg
        ks = np.asarray(ks, dtype=np.intp)
        th, c, s, eyes = self._eyes(ks) if eyes is None else eyes
        rel = ph.pos[None, :, :] - eyes[:, None, :]                 # (F, N, 2)
        d2 = np.einsum("fnj,fnj->fn", rel, rel)
        mask = (d2 <= cfg.range_m ** 2) & (d2 >= cfg.min_range_m ** 2)
        mask[np.arange(len(ks)), ks] = False
        fi, j = np.nonzero(mask)
        if len(fi):   # field-of-view prefilter on the few in range, then the exact image test
            rx, ry = rel[fi, j, 0], rel[fi, j, 1]
            fwd = rx * c[fi] + ry * s[fi]
            # distance of the centre outside the nearer edge of the field-of-view wedge
            out = np.abs(ry * c[fi] - rx * s[fi]) * self._cos_half - fwd * self._sin_half
            sure = (fwd > 0) & (out <= 0)      # centre in view: so is (part of) the hull
            edge = ~sure & (out <= self.hull_r) & (fwd > -self.hull_r)
            if edge.any():
                e = np.flatnonzero(edge)
                sure[e[self._in_image(j[e], eyes[fi[e]], c[fi[e]], s[fi[e]])]] = True
            fi, j = fi[sure], j[sure]
        if len(fi):
            query, shapes, filt = ph.space.segment_query_first, ph.shapes, self._own_filter
            clear = np.zeros(len(fi), dtype=bool)
            for m, (f, t) in enumerate(zip(fi.tolist(), j.tolist(), strict=True)):
                hit = query(tuple(eyes[f]), tuple(ph.pos[t]), 0.0, filt[ks[f]])
                clear[m] = hit is None or hit.shape is shapes[t]
            fi, j = fi[clear], j[clear]
        own = ph.pos[j] - ph.pos[ks[fi]]
        dist = np.hypot(own[:, 0], own[:, 1])
        bearing = np.arctan2(own[:, 1] * c[fi] - own[:, 0] * s[fi],
                             own[:, 0] * c[fi] + own[:, 1] * s[fi])
        optical = np.sqrt(d2[fi, j])
        if len(ks) == 1:
            return [(j, dist, bearing, optical)]
        cut = [0, *np.searchsorted(fi, np.arange(1, len(ks))).tolist(), len(fi)]
        return [(j[a:b], dist[a:b], bearing[a:b], optical[a:b])
                for a, b in zip(cut[:-1], cut[1:], strict=True)]

    def _in_image(self, idx, eyes, c, s) -> np.ndarray:
        """Does hull idx[m] appear in the image of the camera at eyes[m] looking along
        (c[m], s[m])?  Its corners in front of the camera are projected (one
        ``cv2.projectPoints`` call for the batch) and the hull is in view when the span of
        their image columns overlaps the image (the world is planar: every point sits on the
        horizon row, which is inside the image)."""
        ph = self.ph
        ang = ph.angle[idx]
        ca, sa = np.cos(ang), np.sin(ang)
        lx, ly = self._corners[:, 0], self._corners[:, 1]
        wx = ph.pos[idx, 0:1] + ca[:, None] * lx - sa[:, None] * ly - eyes[:, 0:1]
        wy = ph.pos[idx, 1:2] + sa[:, None] * lx + ca[:, None] * ly - eyes[:, 1:2]
        z = wx * c[:, None] + wy * s[:, None]          # depth along the optical axis
        x = wx * s[:, None] - wy * c[:, None]          # right of the axis (image u grows)
        front = z > 1e-6
        pts = np.stack([x, np.zeros_like(x), np.where(front, z, 1.0)], axis=-1)
        uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, None)
        u = uv.reshape(len(idx), 4, 2)[..., 0]
        umin = np.where(front, u, np.inf).min(axis=1)
        umax = np.where(front, u, -np.inf).max(axis=1)
        row_ok = 0 <= self.K[1, 2] < self.cfg.height_px
        return front.any(axis=1) & (umax >= 0) & (umin < self.cfg.width_px) & row_ok

    def _neighbours(self, k: int, rng, compass_rad: float, idx, d, phi, optical
                    ) -> tuple[wire.Detection, ...]:
        """Detections from the hulls in view: idx, centre-to-centre range d and bearing phi,
        camera-to-centre range ``optical`` (what the detection probability depends on)."""
        if not len(idx):
            return ()
        keep = rng.random(len(idx)) < detection_probability(optical, self.cfg)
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

    def _obstacles(self, k: int, compass_err: float, rays: np.ndarray
                   ) -> tuple[tuple[float, float], ...]:
        """Hit points of the rays (angles relative to the heading) on rocks and walls."""
        if not len(rays):
            return ()
        ph, R = self.ph, self.cfg.range_m
        th = ph.angle[k]
        cam = (ph.pos[k, 0] + ph.half[0] * math.cos(th), ph.pos[k, 1] + ph.half[0] * math.sin(th))
        out = []
        cx, cy = float(ph.pos[k, 0]), float(ph.pos[k, 1])
        ce, se = math.cos(compass_err), math.sin(compass_err)
        query, filt = ph.space.segment_query_first, self._static_filter
        for a in th + rays:
            hit = query(cam, (cam[0] + R * math.cos(a), cam[1] + R * math.sin(a)), 0.0, filt)
            if hit is not None:
                dx, dy = hit.point.x - cx, hit.point.y - cy
                out.append((ce * dx - se * dy, se * dx + ce * dy))
        return tuple(out)

    def _rays_many(self, ks, eyes=None) -> list[np.ndarray]:
        """Per camera, the ray angles (relative to its heading) whose segment can meet a rock
        or a wall: an exact prefilter by the rocks' bounding circles and the walls' distance
        (numpy), from each camera's cached static neighbourhood."""
        all_rays = self._ray_angles
        ks = np.asarray(ks, dtype=np.intp)
        th, _, _, eyes = self._eyes(ks) if eyes is None else eyes
        self._refresh_static(ks, eyes)
        out = []
        for f, k in enumerate(ks.tolist()):
            rocks = self._near_rocks[k]
            if self._near_wall[k]:
                out.append(all_rays)
            elif not len(rocks):
                out.append(all_rays[:0])
            else:
                rel = self._rock_c[rocks] - eyes[f]
                d = np.hypot(rel[:, 0], rel[:, 1])
                rad = self._rock_r[rocks]
                b = np.arctan2(rel[:, 1], rel[:, 0]) - th[f]
                span = np.arcsin(np.minimum(1.0, rad / np.maximum(d, 1e-12)))
                span = np.where(d <= rad, np.pi, span) + 1e-9
                span = np.where(d <= self.cfg.range_m + rad, span, -1.0)   # out of reach
                off = (all_rays[:, None] - b[None, :] + np.pi) % (2 * np.pi) - np.pi
                out.append(all_rays[np.any(np.abs(off) <= span[None, :], axis=1)])
        return out

    def _refresh_static(self, ks: np.ndarray, eyes: np.ndarray) -> None:
        """Cache, per camera, the rocks within reach of its eye (range + rock radius +
        :data:`STATIC_MARGIN`) and whether a wall is; recomputed once the eye has moved more
        than the margin, so the cache never misses a rock or a wall within range."""
        moved = np.hypot(*(eyes - self._static_ref[ks]).T) > STATIC_MARGIN
        if not moved.any():
            return
        R = self.cfg.range_m + STATIC_MARGIN
        x0, y0, x1, y1 = self._arena
        for f in np.flatnonzero(moved).tolist():
            k, (ex, ey) = int(ks[f]), eyes[f]
            self._static_ref[k] = eyes[f]
            self._near_wall[k] = ex - x0 < R or x1 - ex < R or ey - y0 < R or y1 - ey < R
            d = np.hypot(self._rock_c[:, 0] - ex, self._rock_c[:, 1] - ey)
            self._near_rocks[k] = np.flatnonzero(d <= R + self._rock_r)
