"""The vehicles' firmware: motion primitives executed per hull (vectorised over the swarm).

A ``Cmd`` with a motion action replaces the running primitive (camera ``Frame`` requests go
to the camera, not here):

* ``TurnTo(h)``: rotate at no more than the yaw-rate limit until the heading is within
  :data:`TURN_TOL_DEG` of ``h`` -> ``done``.
* ``Go(d, h)``: turn to ``h`` (no translation until within :data:`GO_TURN_TOL_DEG`), then
  move at up to ``max_speed`` along ``h`` until the autopilot's OWN dead-reckoned distance
  along the track (signed: drifting backwards counts against it) reaches ``d``: the speed
  profile brakes toward the end and closes the last centimetres with a position loop, so
  it stops on the dead-reckoned end (overshoot is corrected) -> ``done`` within
  :data:`ARRIVED_M` and slower than :data:`SETTLED_MPS`, then holds there.  ``blocked``
  when it keeps pushing into an obstacle, a wall or a hull for :data:`PUSH_BLOCK_S` (reason ``contact``), or when its
  dead-reckoned progress over ``vehicle.blocked_after_s`` is below
  :data:`MIN_PROGRESS_FRAC` of full speed (reason ``no-progress``).  A blocked hull holds.
* ``Stop``: hold position -> ``stopped``.  Whenever a hull is not moving along a track
  (idle, turning, done, blocked, stopped) it keeps station softly on the point where the
  primitive started / ended (at most 0.1 m/s of correction), so a current or a push does
  not carry it away.

Headings are compass headings: the firmware steers by its compass, so a compass bias
turns the true track by the bias (and, in the "physical" error model, by the hull's
heading bias).  Compass white noise is taken as filtered out by the firmware.

Movement error models (``[noise] move``):

* ``paper`` — the paper's delta_move as printed ("the image and movement errors are within
  +-10 % of d_e and phi_e"): for each ``Go`` of length d a distance error
  u ~ U(-move_frac, move_frac) x d_e and a heading error w ~ U(-move_frac, move_frac) x
  phi_e are drawn; the dead-reckoning scale is d / max(d + u, 0), so the true distance
  covered is d + u (never negative), and the firmware steers the leg w off its heading
  (like a heading bias for that leg; turns and holds are not affected).
* ``relative`` — each ``Go``'s length times g ~ U(1 - move_frac, 1 + move_frac): the
  dead-reckoning scale is 1/g, so the true distance covered is g * d, no heading error
  (shoal's reading; this model was called ``paper`` before #15).
* ``physical`` — per hull, drawn once: a dead-reckoning scale error ~ N(1, speed_scale_sd)
  and a heading bias ~ N(0, heading_bias_deg) (heading_bias_deg read as the spread of the
  per-hull bias; docs/world.md).

The odometry in ``Sense`` is the same dead-reckoning sensor (same scale; with ``paper``, the
leg's heading error hidden too), so a vehicle cannot undo the movement error from its own
odometry.
"""

import math
from collections.abc import Sequence

import numpy as np

from shoal import wire
from shoal.scenario import Scenario

IDLE, TURN, GO_TURN, GO_MOVE, HOLD = range(5)
#: modes that steer the heading (lookup by mode)
_STEERS = np.array([False, True, True, True, False])
TURN_TOL_DEG = 0.5
GO_TURN_TOL_DEG = 2.0
#: a Go is done when within ARRIVED_M of its (dead-reckoned) end and slower than SETTLED_MPS
ARRIVED_M = 0.01
SETTLED_MPS = 0.02
PUSH_BLOCK_S = 0.25
MIN_PROGRESS_FRAC = 0.1
#: the no-progress test is off in the last FINAL_APPROACH_M (the slow final approach)
FINAL_APPROACH_M = 0.5
#: speed profile of a Go: min(max_speed, sqrt(2 a |rem|) + 0.05, gain * |rem|)
APPROACH_DECEL = 0.25
APPROACH_GAIN = 1.5


class Autopilots:
    """One autopilot per hull; index k is vehicle ``ids[k]``."""

    def __init__(self, s: Scenario, ids: Sequence[int], rngs: Sequence[np.random.Generator],
                 headings_rad: np.ndarray, positions: np.ndarray):
        n = len(ids)
        self.ids = list(ids)
        self.rngs = list(rngs)
        self.vmax = s.vehicle.max_speed
        self.wmax = math.radians(s.vehicle.yaw_rate_deg_s)
        self.dt = s.world.dt
        self.blocked_after = s.vehicle.blocked_after_s
        self.noise = s.noise
        self.d_e, self.phi_e = s.pattern.d_e, math.radians(s.pattern.phi_e_deg)
        self.mode = np.full(n, IDLE)
        self.seq = np.zeros(n, dtype=np.int64)
        self.state = ["idle"] * n
        self.reason = [""] * n
        self.target = np.array(headings_rad, dtype=float)  # compass heading (rad)
        self.goal = np.zeros(n)            # Go distance (dead-reckoned m)
        self.travelled = np.zeros(n)       # dead-reckoned m of the current primitive
        self.push_t = np.zeros(n)
        self.ref_t = np.zeros(n)
        self.ref_travel = np.zeros(n)
        self.hold_xy = np.array(positions, dtype=float).reshape(n, 2)
        if s.noise.move == "physical":
            self.scale = np.array([1.0 + r.normal(0.0, s.noise.speed_scale_sd)
                                   for r in self.rngs])
            self.heading_bias = np.radians([r.normal(0.0, 1.0) * s.noise.heading_bias_deg
                                            for r in self.rngs])
        else:
            self.scale = np.ones(n)
            self.heading_bias = np.zeros(n)
        self.changed: set[int] = set()

    # ------------------------------------------------------------------ commands
    def command(self, k: int, seq: int, action, now: float, pos: np.ndarray) -> None:
        """Start primitive ``action`` (TurnTo | Go | Stop) number ``seq`` on hull k."""
        self.seq[k] = seq
        self.travelled[k] = 0.0
        self.push_t[k] = 0.0
        self.reason[k] = ""
        self.hold_xy[k] = pos
        if isinstance(action, wire.Stop):
            self.mode[k], self.state[k] = HOLD, "stopped"
        elif isinstance(action, wire.TurnTo):
            self.target[k] = math.radians(action.heading_deg)
            self.mode[k], self.state[k] = TURN, "running"
        elif isinstance(action, wire.Go):
            self.target[k] = math.radians(action.heading_deg)
            self.goal[k] = action.distance_m
            if self.noise.move == "relative":
                g = self.rngs[k].uniform(1.0 - self.noise.move_frac, 1.0 + self.noise.move_frac)
                self.scale[k] = 1.0 / g
            elif self.noise.move == "paper":
                self._paper_leg_error(k, action.distance_m)
            self.mode[k], self.state[k] = GO_TURN, "running"
        else:  # pragma: no cover - the world filters actions
            raise TypeError(f"not a motion primitive: {action!r}")
        if self.noise.move == "paper" and not isinstance(action, wire.Go):
            self.heading_bias[k] = 0.0  # the heading error is the leg's only
        self.changed.add(k)

    def _paper_leg_error(self, k: int, d: float) -> None:
        """``noise.move = "paper"``: this leg's distance error within +-move_frac x d_e and
        heading error within +-move_frac x phi_e (module doc), both uniform."""
        f = self.noise.move_frac
        u = self.rngs[k].uniform(-f, f) * self.d_e
        w = self.rngs[k].uniform(-f, f) * self.phi_e
        true = max(d + u, 0.0)
        self.scale[k] = d / true if true > 1e-6 * max(d, 1e-9) else 1e6
        self.heading_bias[k] = w

    def failsafe(self, k: int, pos: np.ndarray) -> None:
        """The vehicle's computer is gone (its process died): the firmware stops the primitive
        and holds where the hull is, as an AUV's lost-link failsafe does, instead of driving
        its last leg blind into the survivors."""
        if self.mode[k] != IDLE:
            self._finish(k, HOLD, "stopped", pos, "link-lost")

    def status(self, k: int) -> wire.Autopilot:
        """The report of hull ``k``.  Progress along the commanded heading is negative when
        the hull was pushed back (a current, a collision); the report says 0 then, since
        ``travelled_m`` is a distance made good (wire.Dist >= 0) — a negative value would
        make every receiver drop the whole Sense as invalid."""
        return wire.Autopilot(seq=int(self.seq[k]), state=self.state[k],
                              travelled_m=max(0.0, float(self.travelled[k])),
                              reason=self.reason[k])

    # ------------------------------------------------------------------ control
    def true_target(self, compass_offset: np.ndarray) -> np.ndarray:
        """World heading (rad) the firmware steers to, given each compass's bias (rad)."""
        return self.target - compass_offset - self.heading_bias

    def hidden_turn(self) -> np.ndarray | None:
        """Each hull's heading error its dead-reckoning sensor does not see (rad): the leg's
        error with ``noise.move = "paper"`` (the odometry reads the commanded track, as the
        scale hides the distance error); None for the other models."""
        return self.heading_bias if self.noise.move == "paper" else None

    def control(self, pos, angle, goal_h) -> tuple[np.ndarray, np.ndarray]:
        """Commanded ground velocity (N, 2) and yaw rate (N,) for this step; ``goal_h`` is
        :meth:`true_target` of this step."""
        err = (goal_h - angle + np.pi) % (2 * np.pi) - np.pi
        w = np.minimum(np.maximum(err / self.dt, -self.wmax), self.wmax) * _STEERS[self.mode]
        # station keeping on the hold point (soft, within thrust) unless moving on a track
        v = np.minimum(np.maximum(0.5 * (self.hold_xy - pos), -0.1), 0.1)
        m = np.flatnonzero(self.mode == GO_MOVE)
        if len(m):
            rem = (self.goal[m] - self.travelled[m]) / np.maximum(self.scale[m], 1e-6)
            a = np.abs(rem)
            mag = np.minimum(np.minimum(np.sqrt(2 * APPROACH_DECEL * a) + 0.05,
                                        APPROACH_GAIN * a), self.vmax)
            sp = np.copysign(mag, rem)
            v[m, 0] = sp * np.cos(goal_h[m])
            v[m, 1] = sp * np.sin(goal_h[m])
        return v, w

    def moving(self) -> np.ndarray:
        """Indices of the hulls moving along a track (a Go past its turn)."""
        return np.flatnonzero(self.mode == GO_MOVE)

    def update(self, now: float, along: np.ndarray, pos, angle, vel, pushing,
               goal_h) -> None:
        """After a physics step: dead reckoning (``along``: each hull's true displacement
        along its track this step), done / blocked transitions.  ``pushing`` (N,) bool."""
        m = self.moving()
        if len(m):
            self.travelled[m] += self.scale[m] * along[m]
        t = np.flatnonzero((self.mode == TURN) | (self.mode == GO_TURN))
        if len(t):
            err = np.abs((goal_h[t] - angle[t] + np.pi) % (2 * np.pi) - np.pi).tolist()
            for k, e in zip(t.tolist(), err, strict=True):
                if self.mode[k] == TURN:
                    if e <= math.radians(TURN_TOL_DEG):
                        self._finish(k, HOLD, "done", pos)
                elif e <= math.radians(GO_TURN_TOL_DEG):
                    self.mode[k] = GO_MOVE
                    self.ref_t[k], self.ref_travel[k] = now, self.travelled[k]
        self.push_t[:] = np.where(pushing & (self.mode == GO_MOVE), self.push_t + self.dt, 0.0)
        if not len(m):
            return
        rem = np.abs(self.remaining()[m])
        done = (rem < ARRIVED_M) & (np.hypot(vel[m, 0], vel[m, 1]) < SETTLED_MPS)
        contact = ~done & (self.push_t[m] >= PUSH_BLOCK_S - 1e-9)
        window = ~done & ~contact & (now - self.ref_t[m] >= self.blocked_after)
        stuck = window & (rem > FINAL_APPROACH_M) & (
            self.travelled[m] - self.ref_travel[m] < MIN_PROGRESS_FRAC * self.vmax
            * self.blocked_after)
        if window.any():   # start the next no-progress window
            w = m[window]
            self.ref_t[w], self.ref_travel[w] = now, self.travelled[w]
        for k in m[done].tolist():
            self._finish(k, HOLD, "done", pos)
        for k in m[contact].tolist():
            self._finish(k, HOLD, "blocked", pos, "contact")
        for k in m[stuck].tolist():
            self._finish(k, HOLD, "blocked", pos, "no-progress")

    def remaining(self) -> np.ndarray:
        """True distance left to go (signed) as the firmware believes it: its dead-reckoned
        shortfall divided by its dead-reckoning scale."""
        return (self.goal - self.travelled) / np.maximum(self.scale, 1e-6)

    def _finish(self, k: int, mode: int, state: str, pos, reason: str = "") -> None:
        self.mode[k], self.state[k], self.reason[k] = mode, state, reason
        self.hold_xy[k] = pos[k]
        self.changed.add(k)

    def take_changed(self) -> list[int]:
        out = sorted(self.changed)
        self.changed.clear()
        return out
