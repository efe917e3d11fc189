"""The rendered camera's image: what a hull's camera sees, drawn with OpenCV and numpy.

The world is planar, so every surface a camera can see is a *vertical face*: a segment of
the plane (``p0 -> p1``) extruded between two heights (``lo``, ``hi``; metres above the
camera's height, which is the hulls' mid-height).  Hull sides carry their vehicle's
fiducial marker (``world/fiducial.py``); rocks are vertical prisms (a circle is a
:data:`CIRCLE_SIDES`-gon), the arena walls face inward.  A frame:

1. water: a vertical grey gradient (light from the surface), the same every frame;
2. faces are moved into the camera frame (x right, y down, z along the optical axis),
   back faces culled, clipped at the near plane and the far plane (``range_m``: beyond the
   visibility range there is only water), projected with the pinhole ``K``
   (``world.camera.intrinsics``: square pixels, hfov from the scenario);
3. painter's algorithm, far to near, with an exact per-pixel depth test: a vertical face's
   depth is the same all down an image column (1/z is linear in the image column), so the
   z-buffer costs one value per column of a face and occlusion by rocks and other hulls
   follows from the drawing;
4. textured faces (hull sides) are warped with ``cv2.warpPerspective`` (a homography per
   face, perspective-correct), flat ones (rocks, walls) filled with a shade of their facing;
5. attenuation: each surface pixel is blended toward the water behind it,
   ``water + (surface - water) * exp(-range / visibility_m)`` (Beer-Lambert contrast loss);
6. ``cv2.GaussianBlur`` (``blur_px``) and Gaussian sensor noise (``noise_grey``; OpenCV's
   generator reseeded from the camera's own stream every frame), quantised to 8 bits.

Images are grey (one channel): the detector works on grey, and it is a third of the work of
colour.  The video tints them (``world/camera_video.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .camera import HULL_HEIGHT_M, intrinsics

#: sides of the prism that stands for a circular rock
CIRCLE_SIDES = 24
#: rocks rise from the sea floor this far below the camera to this far above it (m)
ROCK_LO, ROCK_HI = -3.0, 1.0
#: arena walls (a harbour basin) span these heights (m)
WALL_LO, WALL_HI = -3.0, 2.0
#: visibility (attenuation length) = range_m / VISIBILITY_DIV: contrast exp(-2.3) = 10 % at
#: the range, where the detector then finds about half the markers at 640 x 480 (docs/camera.md)
VISIBILITY_DIV = 2.3
_ZERO3 = np.zeros(3)
#: surface kinds
HULL, ROCK, WALL = 0, 1, 2


@dataclass(frozen=True)
class Look:
    """Optical parameters of the rendering (defaults documented in docs/camera.md)."""

    width: int = 640
    height: int = 480
    hfov_deg: float = 60.0
    far_m: float = 7.0           # the scenario's camera.range_m: nothing is drawn beyond
    near_m: float = 0.05
    visibility_m: float = 7.0 / VISIBILITY_DIV   # attenuation length (m)
    blur_px: float = 0.7
    noise_grey: float = 3.0
    water_top: float = 125.0
    water_bottom: float = 70.0
    rock_grey: float = 75.0
    wall_grey: float = 95.0

    @classmethod
    def from_camera(cls, cam, **over) -> Look:
        """From a scenario's ``[camera]``: size, field of view, far plane = ``range_m`` and
        visibility ``range_m /`` :data:`VISIBILITY_DIV` (the camera range is the visibility
        range: contrast is 10 % there)."""
        base = {"width": cam.width_px, "height": cam.height_px, "hfov_deg": cam.hfov_deg,
                "far_m": cam.range_m, "visibility_m": cam.range_m / VISIBILITY_DIV}
        return cls(**{**base, **over})


@dataclass(frozen=True)
class Faces:
    """Vertical faces: ``p0``, ``p1`` (M, 2) in the world plane, seen from outside with
    ``p0`` on the left (outward normal = (e_y, -e_x), e = p1 - p0); heights ``lo``, ``hi``
    (M,); ``grey`` (M,) base shade; ``tex`` (M,) texture index or -1 (flat); ``kind``
    (M,) HULL / ROCK / WALL; ``owner`` (M,) hull index or -1."""

    p0: np.ndarray
    p1: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    grey: np.ndarray
    tex: np.ndarray
    kind: np.ndarray
    owner: np.ndarray

    @staticmethod
    def of(p0, p1, lo, hi, grey, tex, kind, owner) -> Faces:
        m = len(p0)
        full = [np.broadcast_to(np.asarray(v, dtype=dt), (m,)).copy()
                for v, dt in ((lo, float), (hi, float), (grey, float), (tex, np.intp),
                              (kind, np.intp), (owner, np.intp))]
        return Faces(np.asarray(p0, float).reshape(m, 2), np.asarray(p1, float).reshape(m, 2),
                     *full)

    def __len__(self) -> int:
        return len(self.p0)

    def take(self, idx) -> Faces:
        return Faces(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))

    @staticmethod
    def concat(parts) -> Faces:
        return Faces(*(np.concatenate([getattr(p, f) for p in parts])
                       for f in Faces.__dataclass_fields__))


def _ring(pts: np.ndarray, ccw: bool) -> tuple[np.ndarray, np.ndarray]:
    """Edges of a closed polygon, oriented CCW (outward faces) or CW (inward faces)."""
    area = 0.5 * np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    if (area > 0) != ccw:
        pts = pts[::-1]
    return pts, np.roll(pts, -1, axis=0)


def static_faces(s, look: Look) -> Faces:
    """Rocks (outward prisms) and the arena walls (facing inward) of a scenario."""
    parts = []
    for ob in s.obstacles:
        if ob.circle is not None:
            a = np.linspace(0.0, 2 * np.pi, CIRCLE_SIDES, endpoint=False)
            # circumscribed polygon: its faces touch the physical circle, never inside it
            r = ob.circle.radius / math.cos(math.pi / CIRCLE_SIDES)
            pts = np.asarray(ob.circle.center) + r * np.stack([np.cos(a), np.sin(a)], axis=1)
        else:
            pts = np.asarray(ob.polygon, dtype=float)
        p0, p1 = _ring(pts, ccw=True)
        parts.append(Faces.of(p0, p1, ROCK_LO, ROCK_HI, look.rock_grey, -1, ROCK, -1))
    (x0, y0), (x1, y1) = s.world.arena
    box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
    p0, p1 = _ring(box, ccw=False)
    parts.append(Faces.of(p0, p1, WALL_LO, WALL_HI, look.wall_grey, -1, WALL, -1))
    return Faces.concat(parts)


def hull_faces(pos: np.ndarray, angle: np.ndarray, half, idx: np.ndarray) -> Faces:
    """The four sides of hulls ``idx`` (CCW: starboard, bow, port, stern); texture index
    ``2 * k`` for the bow and stern (``width``), ``2 * k + 1`` for the sides (``length``)."""
    idx = np.asarray(idx, dtype=np.intp)
    hx, hy = half
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])    # CCW from stern-right
    c, s = np.cos(angle[idx]), np.sin(angle[idx])
    wx = pos[idx, 0:1] + c[:, None] * local[:, 0] - s[:, None] * local[:, 1]
    wy = pos[idx, 1:2] + s[:, None] * local[:, 0] + c[:, None] * local[:, 1]
    corners = np.stack([wx, wy], axis=-1)                     # (n, 4, 2)
    p0 = corners.reshape(-1, 2)
    p1 = np.roll(corners, -1, axis=1).reshape(-1, 2)
    side = np.tile([1, 0, 1, 0], len(idx))                     # starboard, bow, port, stern
    owner = np.repeat(idx, 4)
    h = HULL_HEIGHT_M / 2
    return Faces.of(p0, p1, -h, h, 0.0, 2 * owner + side, HULL, owner)


class Renderer:
    """Draws frames of one camera model; ``textures[i]`` is the grey texture of index i."""

    def __init__(self, look: Look, static: Faces, textures: list[np.ndarray]):
        self.look = look
        self.K = intrinsics(look.hfov_deg, look.width, look.height)
        self.f, self.cx, self.cy = self.K[0, 0], self.K[0, 2], self.K[1, 2]
        self.static = static
        self.textures = [np.ascontiguousarray(t, dtype=np.float32) for t in textures]
        rows = np.arange(look.height, dtype=np.float32)
        water = look.water_top + (look.water_bottom - look.water_top) * rows / (look.height - 1)
        self.water = np.repeat(water[:, None], look.width, axis=1).astype(np.float32)
        self._rows = rows[:, None]
        self._cols = np.arange(look.width, dtype=np.float64)
        self._col_ray = np.sqrt(1.0 + ((self._cols - self.cx) / self.f) ** 2)
        mid = 0.5 * (static.p0 + static.p1)
        self._static_mid = mid
        self._static_half = 0.5 * np.hypot(*(static.p1 - static.p0).T)
        self._noise = np.empty((look.height, look.width), dtype=np.float32)
        self.faces_drawn = 0

    # ------------------------------------------------------------------ geometry
    def _in_reach(self, eye: np.ndarray) -> Faces:
        d = np.hypot(*(self._static_mid - eye).T) - self._static_half
        return self.static.take(np.flatnonzero(d <= self.look.far_m))

    def project(self, eye, heading: float, faces: Faces):
        """Faces in front of the camera: (index, u0, u1, z0, z1, s0, s1), clipped at the
        near plane; ``s`` is the position along the face (0 at p0, 1 at p1)."""
        c, s = math.cos(heading), math.sin(heading)
        d0, d1 = faces.p0 - eye, faces.p1 - eye
        e = faces.p1 - faces.p0
        facing = (d0[:, 0] * e[:, 1] - d0[:, 1] * e[:, 0]) < 0     # eye on the outward side
        x0, x1 = d0 @ (s, -c), d1 @ (s, -c)
        z0, z1 = d0 @ (c, s), d1 @ (c, s)
        near = self.look.near_m
        keep = facing & ((z0 > near) | (z1 > near))
        idx = np.flatnonzero(keep)
        x0, x1, z0, z1 = x0[idx], x1[idx], z0[idx], z1[idx]
        s0, s1 = np.zeros(len(idx)), np.ones(len(idx))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (near - z0) / (z1 - z0)
        lo = z0 < near                       # p0 behind the near plane: move it up to it
        s0 = np.where(lo, t, s0)
        x0 = np.where(lo, x0 + t * (x1 - x0), x0)
        z0 = np.where(lo, near, z0)
        hi = z1 < near
        s1 = np.where(hi, t, s1)
        x1 = np.where(hi, x0 + t * (x1 - x0), x1)     # only one end can be behind
        z1 = np.where(hi, near, z1)
        ends = np.zeros((2 * len(idx), 1, 3))        # the pinhole K, as the geometric camera
        ends[0::2, 0, 0], ends[0::2, 0, 2] = x0, z0
        ends[1::2, 0, 0], ends[1::2, 0, 2] = x1, z1
        uv, _ = cv2.projectPoints(ends, _ZERO3, _ZERO3, self.K, None)
        u0, u1 = uv[0::2, 0, 0], uv[1::2, 0, 0]
        vis = (np.maximum(u0, u1) >= 0) & (np.minimum(u0, u1) <= self.look.width - 1) \
            & (u1 > u0)
        return idx[vis], u0[vis], u1[vis], z0[vis], z1[vis], s0[vis], s1[vis]

    # ------------------------------------------------------------------ drawing
    def render(self, eye, heading: float, dynamic: Faces | None, rng) -> np.ndarray:
        """A grey uint8 image of the camera at ``eye`` (the bow, world plane) looking along
        ``heading`` (rad), with the static scene plus ``dynamic`` faces (the other hulls)."""
        faces, proj = self._visible(eye, heading, dynamic)
        return self.finish(self._paint(faces, proj, (0, 0, self.look.width, self.look.height)),
                           rng)

    def draw_hulls(self, eye, heading: float, dynamic: Faces | None, margin: int):
        """Only the part of the image where hulls can appear: their projected bounding box
        (before occlusion) plus ``margin`` pixels, drawn noise-free with everything in front
        of or behind them.  ``(float32 image, (x0, y0, x1, y1))``, or ``(None, None)`` when
        no hull face is in front of the camera (then nothing is drawn at all)."""
        faces, proj = self._visible(eye, heading, dynamic)
        idx, u0, u1, z0, z1 = proj[:5]
        hull = faces.kind[idx] == HULL
        if not hull.any():
            return None, None
        zmin = np.minimum(z0[hull], z1[hull])
        top = self.cy - self.f * faces.hi[idx[hull]] / zmin
        bot = self.cy - self.f * faces.lo[idx[hull]] / zmin
        W, H = self.look.width, self.look.height
        view = (max(0, math.floor(u0[hull].min()) - margin),
                max(0, math.floor(top.min()) - margin),
                min(W, math.ceil(u1[hull].max()) + 1 + margin),
                min(H, math.ceil(bot.max()) + 1 + margin))
        if view[2] <= view[0] or view[3] <= view[1]:
            return None, None
        return self._paint(faces, proj, view), view

    def _visible(self, eye, heading: float, dynamic: Faces | None):
        eye = np.asarray(eye, dtype=float)
        faces = self._in_reach(eye)
        if dynamic is not None and len(dynamic):
            faces = Faces.concat([faces, dynamic])
        return faces, self.project(eye, heading, faces)

    def _paint(self, faces: Faces, proj, view) -> np.ndarray:
        """Painter's algorithm, far to near, with the per-pixel depth test, into the
        ``view`` rectangle of the image (x0, y0, x1, y1; exclusive ends)."""
        x0, y0, x1, y1 = view
        img = self.water[y0:y1, x0:x1].copy()
        zpix = np.full(img.shape, np.inf, dtype=np.float32)
        idx, u0, u1, z0, z1, s0, s1 = proj
        for m in np.argsort(-np.maximum(z0, z1), kind="stable"):
            self._draw(img, zpix, view, faces, int(idx[m]), u0[m], u1[m], z0[m], z1[m], s0[m],
                       s1[m])
        return img

    def finish(self, img: np.ndarray, rng) -> np.ndarray:
        """Blur, sensor noise (from ``rng``), 8 bits, of a whole image or a crop of one."""
        look = self.look
        img = cv2.GaussianBlur(img, (0, 0), look.blur_px) if look.blur_px > 0 else img.copy()
        if look.noise_grey > 0:
            # cv2.randn is 3x faster than numpy's normals; it is seeded from the camera's
            # own stream each frame, so the image stays a function of (scenario, seed)
            noise = self._noise if img.shape == self._noise.shape else np.empty_like(img)
            cv2.setRNGSeed(int(rng.integers(2**31 - 1)))
            cv2.randn(noise, 0.0, look.noise_grey)
            img += noise
        return cv2.convertScaleAbs(img)     # rounds and saturates to 0..255

    def _draw(self, img, zpix, view, faces: Faces, i, u0, u1, z0, z1, s0, s1) -> None:
        """Draw face i into ``img`` / ``zpix``, which hold the ``view`` rectangle."""
        look = self.look
        x0, y0, x1, y1 = view
        c0, c1 = max(x0, math.ceil(u0)), min(x1 - 1, math.floor(u1))
        if c1 < c0:
            return
        cols = self._cols[c0:c1 + 1]
        w = (cols - u0) / (u1 - u0)
        invz = (1 - w) / z0 + w / z1                           # 1/z is linear in u
        z = 1.0 / invz
        rng_h = z * self._col_ray[c0:c1 + 1]                   # horizontal range per column
        inside = rng_h <= look.far_m
        if not inside.any():
            return
        top = self.cy - self.f * faces.hi[i] * invz
        bot = self.cy - self.f * faces.lo[i] * invz
        r0, r1 = max(y0, math.ceil(top.min())), min(y1 - 1, math.floor(bot.max()))
        if r1 < r0:
            return
        rows = self._rows[r0:r1 + 1]
        zf = z.astype(np.float32)
        roi_z = zpix[r0 - y0:r1 + 1 - y0, c0 - x0:c1 + 1 - x0]
        mask = (rows >= top) & (rows <= bot) & (zf < roi_z) & inside
        if not mask.any():
            return
        roi = img[r0 - y0:r1 + 1 - y0, c0 - x0:c1 + 1 - x0]
        surface = self._surface(faces, i, (u0, u1), (z0, z1), (s0, s1), (c0, r0),
                                roi.shape)
        a = np.exp(-rng_h / look.visibility_m).astype(np.float32)
        water = self.water[r0:r1 + 1, c0:c1 + 1]     # attenuate toward the water, not the
        shaded = water + (surface - water) * a         # surface behind (which is hidden)
        np.copyto(roi, shaded, where=mask)
        np.copyto(roi_z, np.broadcast_to(zf, roi_z.shape), where=mask)
        self.faces_drawn += 1

    def _surface(self, faces: Faces, i, us, zs, ss, origin, shape):
        """The face's own grey values over the ROI (before attenuation)."""
        t = faces.tex[i]
        if t < 0:
            e = faces.p1[i] - faces.p0[i]
            n = np.array([e[1], -e[0]]) / max(float(np.hypot(*e)), 1e-12)
            light = 0.8 + 0.2 * float(n @ (0.6, 0.8))        # a soft fixed light direction
            return np.float32(faces.grey[i] * light)
        tex = self.textures[t]
        th, tw = tex.shape
        (u0, u1), (z0, z1), (s0, s1), (c0, r0) = us, zs, ss, origin
        hi, lo = faces.hi[i], faces.lo[i]
        src = np.float32([[s0 * tw - 0.5, -0.5], [s1 * tw - 0.5, -0.5],
                          [s1 * tw - 0.5, th - 0.5], [s0 * tw - 0.5, th - 0.5]])
        dst = np.float32([[u0 - c0, self.cy - self.f * hi / z0 - r0],
                          [u1 - c0, self.cy - self.f * hi / z1 - r0],
                          [u1 - c0, self.cy - self.f * lo / z1 - r0],
                          [u0 - c0, self.cy - self.f * lo / z0 - r0]])
        M = cv2.getPerspectiveTransform(src, dst)
        return cv2.warpPerspective(tex, M, (shape[1], shape[0]), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_REPLICATE)
