"""Fiducial markers on the hulls, and their detection and pose in a rendered image.

Every side of hull ``id`` carries ArUco marker ``id`` (4x4 bits + a one-cell black border,
the smallest 4x4 dictionary that holds every vehicle id: DICT_4X4_50 up to 49 vehicles,
then _100, _250, _1000), side :func:`marker_side` (75 % of the hull's height or width,
whichever is smaller), centred on a light hull paint that is its quiet zone.

Detection (:class:`MarkerDetector`) is OpenCV's: ``cv2.aruco.ArucoDetector`` (adaptive
threshold, quad fit, bit decoding with error correction, sub-pixel corners), then
``cv2.solvePnP(..., SOLVEPNP_IPPE_SQUARE)`` with the marker's known side gives the
marker's centre and normal in the camera frame.  The hull's centre is the marker centre
pushed into the hull along the horizontal part of the normal by the mean of the hull's
half length and half width (the camera cannot tell a bow marker from a side marker: the
error is +-(length - width) / 4, 2.5 cm for the CISCREA).  Range and bearing are then from
the observer's centre (the camera sits ``eye_m`` ahead of it, on the bow), like the
geometric camera's.  Misses, misreads and range / bearing errors are the detector's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

#: the 4x4 ArUco dictionaries, smallest first, with their sizes
DICTIONARIES = ((cv2.aruco.DICT_4X4_50, 50), (cv2.aruco.DICT_4X4_100, 100),
                (cv2.aruco.DICT_4X4_250, 250), (cv2.aruco.DICT_4X4_1000, 1000))
#: marker cells across (4 bits + 1 border cell each side)
CELLS = 6
#: texture pixels per marker cell
TEXELS_PER_CELL = 4
#: marker side as a fraction of the smaller of the hull face's height and width
MARKER_FRAC = 0.75
#: sub-pixel corner window as a fraction of a marker cell: OpenCV's default 0.3 leaves a
#: +3.5 % range bias at 6 m (blur and low contrast shrink the thresholded border); 0.6-0.7
#: removes most of it, 0.8 and more overshoot into the next cell (docs/camera.md)
REFINE_WINDOW = 0.65
#: grey levels of the paint (before attenuation)
BLACK, WHITE, HULL_PAINT = 25.0, 235.0, 190.0


def dictionary_for(max_id: int):
    """The smallest 4x4 dictionary holding ids 0..max_id (ValueError beyond 999)."""
    for code, size in DICTIONARIES:
        if max_id < size:
            return cv2.aruco.getPredefinedDictionary(code)
    raise ValueError(f"no ArUco 4x4 dictionary holds vehicle id {max_id} (at most 999)")


def marker_side(length_m: float, width_m: float, height_m: float) -> float:
    return MARKER_FRAC * min(length_m, width_m, height_m)


def face_texture(dictionary, vid: int, face_w: float, face_h: float, side: float) -> np.ndarray:
    """Grey texture of one hull side: paint with marker ``vid`` centred on it."""
    texel = side / (CELLS * TEXELS_PER_CELL)
    tw, th = max(1, round(face_w / texel)), max(1, round(face_h / texel))
    n = CELLS * TEXELS_PER_CELL
    bits = cv2.aruco.generateImageMarker(dictionary, int(vid), n, borderBits=1)
    tex = np.full((th, tw), HULL_PAINT, dtype=np.float32)
    r, c = (th - n) // 2, (tw - n) // 2
    if r < 0 or c < 0:
        raise ValueError(f"a {side} m marker does not fit a {face_w} x {face_h} m face")
    tex[r:r + n, c:c + n] = np.where(bits > 127, WHITE, BLACK)
    return tex


def hull_textures(ids, length_m: float, width_m: float, height_m: float) -> list[np.ndarray]:
    """Textures for ``render.hull_faces``: index 2k the bow / stern of hull k (``width_m``
    wide), 2k + 1 its sides (``length_m`` wide)."""
    dictionary = dictionary_for(max(ids))
    side = marker_side(length_m, width_m, height_m)
    out = []
    for vid in ids:
        out.append(face_texture(dictionary, vid, width_m, height_m, side))
        out.append(face_texture(dictionary, vid, length_m, height_m, side))
    return out


@dataclass(frozen=True)
class Sighting:
    """A decoded marker: its id, the target hull's centre in the observer's body frame
    (``fwd`` along the heading, ``left`` to port, metres, from the observer's centre), the
    marker's side in pixels and its image corners (4, 2)."""

    id: int
    fwd: float
    left: float
    side_px: float
    corners: np.ndarray


class MarkerDetector:
    """ArUco detection + IPPE square pose, for one camera model (``K``, no distortion)."""

    def __init__(self, K: np.ndarray, max_id: int, side_m: float, centre_m: float,
                 eye_m: float, refine: bool = True):
        self.K = np.asarray(K, dtype=np.float64)
        #: the full image's larger side (the principal point is the centre)
        self.full_px = 2 * max(self.K[0, 2], self.K[1, 2])
        self.side = side_m
        self.centre_m = centre_m
        self.eye_m = eye_m
        params = cv2.aruco.DetectorParameters()
        if refine:
            params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
            params.relativeCornerRefinmentWinSize = REFINE_WINDOW
        self.params = params
        self._rates = (params.minMarkerPerimeterRate, params.maxMarkerPerimeterRate)
        self._crop_px = self.full_px
        self.detector = cv2.aruco.ArucoDetector(dictionary_for(max_id), params)
        h = side_m / 2   # corner order of the detector: top-left, top-right, bottom-right, -left
        self.obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)

    def detect(self, img: np.ndarray, origin=(0, 0)) -> list[Sighting]:
        """Markers in ``img``, a crop of the full image whose top-left pixel is ``origin``
        (x, y).  The detector's perimeter limits, which OpenCV takes relative to the image
        size, are rescaled so that a crop accepts exactly the markers the full image would."""
        self._scale_rates(max(img.shape))
        corners, ids, _ = self.detector.detectMarkers(img)
        if ids is None:
            return []
        out = []
        shift = np.asarray(origin, dtype=np.float64)
        for c, i in zip(corners, ids.ravel().tolist(), strict=True):
            quad = c.reshape(4, 2).astype(np.float64) + shift
            pose = self.centre(quad)
            if pose is not None:
                side = float(np.mean(np.hypot(*(quad - np.roll(quad, -1, axis=0)).T)))
                out.append(Sighting(int(i), pose[0], pose[1], side, quad))
        return out

    def _scale_rates(self, crop_px: int) -> None:
        if crop_px == self._crop_px:
            return
        k = self.full_px / crop_px
        self.params.minMarkerPerimeterRate = self._rates[0] * k
        self.params.maxMarkerPerimeterRate = self._rates[1] * k
        self.detector.setDetectorParameters(self.params)
        self._crop_px = crop_px

    def centre(self, quad: np.ndarray) -> tuple[float, float] | None:
        """(fwd, left) of the hull behind the marker with image corners ``quad``."""
        ok, rvec, tvec = cv2.solvePnP(self.obj, quad.astype(np.float64), self.K, None,
                                      flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if not ok:
            return None
        t = tvec.ravel()
        normal = cv2.Rodrigues(rvec)[0][:, 2]      # out of the marker, toward the camera
        nx, nz = float(normal[0]), float(normal[2])
        norm = math.hypot(nx, nz)
        if norm < 1e-6 or not np.all(np.isfinite(t)) or t[2] <= 0:
            return None
        nx, nz = nx / norm, nz / norm
        if nx * t[0] + nz * t[2] > 0:              # must face the camera
            nx, nz = -nx, -nz
        x, z = t[0] - nx * self.centre_m, t[2] - nz * self.centre_m
        return z + self.eye_m, -x
