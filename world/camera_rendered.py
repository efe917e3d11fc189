"""The rendered camera (``[camera] mode = "rendered"``): image -> ArUco -> Detection.

Same interface, timing and message as the geometric camera (``world/camera.py``, whose
:class:`~shoal.world.camera.Cameras` this class extends): a ``Frame`` request is served at
the heading of that moment, one per ``frame_interval_s``, delivered ``latency_s`` of sim
time later (rendering costs wall time, never sim time), as a ``wire.CameraFrame`` in the
vehicle's compass-aligned frame.  Per frame:

1. dropout / blackout exactly as the geometric camera (``ok=False``, nothing rendered);
2. the image (``world/render.py``): the scene as seen from the middle of the bow, at the
   hull's true heading, with every other hull within ``range_m`` carrying its marker;
   A frame without a hull in the picture is not drawn; otherwise only the hulls' bounding
   box (plus a margin wider than the detector's threshold window) is blurred, noised and
   searched (:meth:`Scene.sight`), which gives the detector the same pixels at a fraction
   of the cost;
3. OpenCV's ArUco detector and IPPE pose (``world/fiducial.py``) on that image.  A marker
   whose id is not another vehicle of the swarm is dropped (counted as ``ghost_ids``); two
   markers of one id in a frame (a hull seen across a corner) give one detection, from the
   larger marker;
4. range and bearing from the observer's centre, bearing added to the compass reading of
   the frame (as the geometric camera does), so the compass error rotates the frame;
5. injected misreads (``misread_p`` and the ``misread`` fault) as in the geometric camera:
   they are a fault of the pipeline, not the image's noise model.

What the geometric camera draws from a noise model (detection probability falloff,
``[noise] image``) is here the detector's own behaviour: small, low-contrast, blurred,
noisy or partly hidden markers are missed or mis-decoded, and their pose error grows with
range.  ``min_range_m`` is not applied (a hull too close simply fills the frame).

Obstacle points are the geometric camera's rays (rocks and walls, ``obstacle_rays`` across
the field of view): a monocular image measures no range to an unmarked rock, so they stand
for the vehicle's obstacle-ranging sensor and stay identical in both modes (the comparison
of the modes is then about the fiducial pipeline only).
"""

from __future__ import annotations

import math

import numpy as np

from shoal import wire
from shoal.scenario import Scenario

from . import fiducial, render
from .camera import HULL_HEIGHT_M, Cameras
from .physics import Physics

#: a detection farther than this from the claimed vehicle's true centre is a misread (m)
MISREAD_M = 1.0
#: pixels around the hulls' bounding box that are drawn, finished and searched (more than
#: the detector's largest threshold window, 23 px, over two, and the blur's reach)
CROP_MARGIN = 16


class Scene:
    """Renders camera k's view of the world now (physics state) and detects markers in it."""

    def __init__(self, s: Scenario, physics: Physics, look: render.Look | None = None):
        self.ph = physics
        self.look = look or render.Look.from_camera(s.camera)
        length, width = 2 * physics.half[0], 2 * physics.half[1]
        textures = fiducial.hull_textures(physics.ids, length, width, HULL_HEIGHT_M)
        self.renderer = render.Renderer(self.look, render.static_faces(s, self.look), textures)
        side = fiducial.marker_side(length, width, HULL_HEIGHT_M)
        self.detector = fiducial.MarkerDetector(
            self.renderer.K, max(physics.ids), side, centre_m=(length + width) / 4,
            eye_m=physics.half[0])
        self._hull_r = math.hypot(*physics.half)
        self._reach = self.look.far_m + self._hull_r
        half_fov = math.radians(self.look.hfov_deg) / 2
        self._cos_half, self._sin_half = math.cos(half_fov), math.sin(half_fov)

    def eye(self, k: int) -> tuple[np.ndarray, float]:
        th = float(self.ph.angle[k])
        return self.ph.pos[k] + self.ph.half[0] * np.array([math.cos(th), math.sin(th)]), th

    def _hulls(self, k: int, eye: np.ndarray, th: float):
        """Faces of the other hulls that can be in the picture: within reach and not wholly
        outside the field-of-view wedge (a hull-radius margin keeps the test conservative)."""
        ph = self.ph
        rel = ph.pos - eye
        c, s = math.cos(th), math.sin(th)
        fwd = rel[:, 0] * c + rel[:, 1] * s
        out = np.abs(rel[:, 0] * s - rel[:, 1] * c) * self._cos_half - fwd * self._sin_half
        near = (np.hypot(rel[:, 0], rel[:, 1]) <= self._reach) & (fwd > -self._hull_r) \
            & (out <= self._hull_r)
        near[k] = False
        idx = np.flatnonzero(near)
        return render.hull_faces(ph.pos, ph.angle, ph.half, idx) if len(idx) else None

    def image(self, k: int, rng) -> np.ndarray:
        """Camera k's whole grey image now (noise from ``rng``)."""
        eye, th = self.eye(k)
        return self.renderer.render(eye, th, self._hulls(k, eye, th), rng)

    def sight(self, k: int, rng, video_rng=None):
        """What camera k's detector finds now: ``(sightings, image)``.

        Only the part of the image where hulls can appear (their projected bounding box
        plus :data:`CROP_MARGIN`) is drawn, blurred, noised and searched: the detector's
        threshold and the blur are local, so the rest (water, rocks) could only cost time;
        a frame without a hull in front of the camera is not drawn at all.  ``image`` is
        None unless ``video_rng`` is given: then it is the whole frame, drawn again and
        finished with that stream (a video never changes the camera's own draws), with the
        crop the detector searched pasted in."""
        eye, th = self.eye(k)
        hulls = self._hulls(k, eye, th)
        raw, view = self.renderer.draw_hulls(eye, th, hulls, CROP_MARGIN)
        sightings, crop = [], None
        if raw is not None:
            crop = self.renderer.finish(raw, rng)
            sightings = self.detector.detect(crop, view[:2])
        if video_rng is None:
            return sightings, None
        full = self.renderer.render(eye, th, hulls, video_rng)
        if crop is not None:
            x0, y0, x1, y1 = view
            full[y0:y1, x0:x1] = crop
        return sightings, full


class RenderedCameras(Cameras):
    """Every hull's rendered camera; see the module docstring."""

    def __init__(self, s: Scenario, physics: Physics, rngs, look: render.Look | None = None):
        super().__init__(s, physics, rngs)
        self.scene = Scene(s, physics, look)
        self._id_index = {v: k for k, v in enumerate(physics.ids)}
        #: hull index -> the stream its kept whole image is finished with (the camera video)
        self.keep: dict[int, np.random.Generator] = {}
        self.last: dict[int, tuple[np.ndarray, list[fiducial.Sighting]]] = {}
        self.ghost_ids = 0
        self.duplicates = 0
        self.detector_misreads = 0

    def take_many(self, ks, seqs, now: float, compass_degs) -> list[wire.CameraFrame]:
        ks = np.asarray(ks, dtype=np.intp)
        rays = self._rays_many(ks)
        out = []
        for k, seq, compass_deg, ray in zip(ks.tolist(), seqs, compass_degs, rays,
                                            strict=True):
            self.frames_taken += 1
            rng = self.rngs[k]
            dropped = rng.random() < self.cfg.dropout
            if now < self.blackout_until[k] or dropped:
                self.last.pop(k, None)
                out.append(wire.CameraFrame(seq=seq, t_taken=now, heading_deg=compass_deg,
                                            ok=False))
                continue
            self.frames_ok += 1
            sightings, img = self.scene.sight(k, rng, self.keep.get(k))
            if img is not None:
                self.last[k] = (img, sightings)
            compass = math.radians(compass_deg)
            neighbours = self._detections(k, rng, compass, sightings)
            self.detections += len(neighbours)
            out.append(wire.CameraFrame(
                seq=seq, t_taken=now, heading_deg=compass_deg, ok=True, neighbours=neighbours,
                obstacles=self._obstacles(k, compass - self.ph.angle[k], ray)))
        return out

    def _detections(self, k: int, rng, compass_rad: float, sightings
                    ) -> tuple[wire.Detection, ...]:
        own = self.ph.ids[k]
        best: dict[int, fiducial.Sighting] = {}
        for sg in sightings:
            if sg.id == own or sg.id not in self._id_index:
                self.ghost_ids += 1
                continue
            if sg.id in best:
                self.duplicates += 1
                if best[sg.id].side_px >= sg.side_px:
                    continue
            best[sg.id] = sg
        if not best:
            return ()
        ids = sorted(best)
        fwd = np.array([best[i].fwd for i in ids])
        left = np.array([best[i].left for i in ids])
        self._count_misreads(k, ids, fwd, left)
        ids = self._inject_misreads(k, rng, ids)
        d, phi = np.hypot(fwd, left), np.arctan2(left, fwd)
        a = compass_rad + phi
        return tuple(wire.Detection(id=int(i), x=float(x), y=float(y))
                     for i, x, y in zip(ids, d * np.cos(a), d * np.sin(a), strict=True))

    def _count_misreads(self, k: int, ids, fwd, left) -> None:
        """Truth check (statistics only): a sighting far from the claimed hull is a misread."""
        th = self.ph.angle[k]
        c, s = math.cos(th), math.sin(th)
        est = self.ph.pos[k] + np.stack([fwd * c - left * s, fwd * s + left * c], axis=1)
        true = self.ph.pos[[self._id_index[i] for i in ids]]
        self.detector_misreads += int(np.sum(np.hypot(*(est - true).T) > MISREAD_M))

    def _inject_misreads(self, k: int, rng, ids: list[int]) -> list[int]:
        """The ``misread_p`` / ``misread`` fault, as in the geometric camera."""
        p = self.misread_p[k]
        if p <= 0:
            return ids
        own = self.ph.ids[k]
        for m in np.flatnonzero(rng.random(len(ids)) < p):
            others = [v for v in self.ph.ids if v not in (ids[m], own)]
            if others:
                ids[m] = others[int(rng.integers(len(others)))]
                self.misreads += 1
        return ids

    def stats(self) -> dict:
        """Rendered-mode counters for the world's report."""
        return {"ghost_ids": self.ghost_ids, "duplicates": self.duplicates,
                "detector_misreads": self.detector_misreads,
                "faces_drawn": self.scene.renderer.faces_drawn}
