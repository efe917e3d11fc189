"""Compass and odometry: what a vehicle knows about its own motion (never a global position).

* Compass: true heading + a bias (``noise.compass_bias_deg``; a ``compass-bias`` fault adds
  a jump to it) + Gaussian white noise of ``noise.compass_deg`` RMS, in [0, 360).  The
  vehicle's *compass-aligned frame* is the world frame turned by its compass error, so a
  world direction at angle a reads a + bias in that frame.
* Odometry: the displacement since the vehicle's previous ``Sense``, measured by the same
  dead-reckoning sensor the autopilot uses (scaled by its movement error), expressed in the
  compass-aligned frame (rotated by the bias; the white noise of the compass averages out
  over the many samples a real DVL/compass integration takes), plus Gaussian noise of
  ``noise.odom_frac`` times the distance on each axis.
"""

import math
from collections.abc import Sequence

import numpy as np

from shoal.scenario import Scenario


class Normals:
    """Standard normal draws per vehicle, taken from its own stream in blocks (one numpy call
    per :data:`BLOCK` draws instead of one per reading; deterministic all the same)."""

    BLOCK = 256

    def __init__(self, rngs: Sequence[np.random.Generator]):
        self.rngs = list(rngs)
        self._buf = [np.empty(0)] * len(self.rngs)
        self._at = [0] * len(self.rngs)

    def take(self, k: int) -> float:
        at = self._at[k]
        if at >= len(self._buf[k]):
            self._buf[k] = self.rngs[k].standard_normal(self.BLOCK).tolist()
            at = 0
        self._at[k] = at + 1
        return self._buf[k][at]


class Compass:
    def __init__(self, s: Scenario, rngs: Sequence[np.random.Generator]):
        self.sd = s.noise.compass_deg
        self.normals = Normals(rngs)
        self.bias = np.full(len(rngs), float(s.noise.compass_bias_deg))

    def offset_rad(self) -> np.ndarray:
        """Each compass's bias (rad): the firmware steers true heading = target - bias."""
        return np.radians(self.bias)

    def read(self, k: int, true_heading_rad: float) -> float:
        noise = self.sd * self.normals.take(k) if self.sd > 0 else 0.0
        return float((math.degrees(true_heading_rad) + self.bias[k] + noise) % 360.0)

    def jump(self, k: int, delta_deg: float) -> None:
        self.bias[k] += delta_deg


class Odometry:
    def __init__(self, s: Scenario, rngs: Sequence[np.random.Generator]):
        self.frac = s.noise.odom_frac
        self.normals = Normals(rngs)
        self.acc = np.zeros((len(rngs), 2))

    def accumulate(self, disp: np.ndarray, scale: np.ndarray,
                   turn_rad: np.ndarray | None = None) -> None:
        """Add one step's true ground displacement (N, 2) seen through each hull's scale and,
        with ``turn_rad`` (N,), turned back by each hull's hidden heading error (the firmware steers ``target - turn``) (the leg's
        error of ``noise.move = "paper"``: the sensor reads the commanded track)."""
        if turn_rad is not None:
            c, s = np.cos(turn_rad), np.sin(turn_rad)
            disp = np.stack([c * disp[:, 0] - s * disp[:, 1], s * disp[:, 0] + c * disp[:, 1]],
                            axis=1)
        self.acc += disp * scale[:, None]

    def read(self, k: int, bias_deg: float) -> tuple[float, float]:
        """Displacement since the previous read, compass-aligned, noisy; resets."""
        dx, dy = self.acc[k].tolist()
        self.acc[k] = 0.0
        b = math.radians(bias_deg)
        c, s = math.cos(b), math.sin(b)
        x, y = c * dx - s * dy, s * dx + c * dy
        d = math.hypot(dx, dy)
        if self.frac > 0 and d > 0:
            sd = self.frac * d
            x, y = x + sd * self.normals.take(k), y + sd * self.normals.take(k)
        return x, y
