"""Going around what the camera sees: the boundary-following escape of a stuck ADWCC loop
and the detour of a hampered transit (``strategy.hampered = "detour"``).

Both are generator procedures (see :mod:`.primitives`) driven by the machine.

* **Escape** (:func:`escape`).  Follow the obstacle boundary: move along the tangent of
  the nearest obstacle point, the side chosen towards the goal and then kept (obstacle
  always on the same side), turning further away ``ESCAPE_TURN_DEG`` at a time while the
  way ahead is blocked, in legs of ``clamp(clearance, 0.5, 1) m``; after each leg look
  towards the goal and leave as soon as the corridor to the goal is clear up to the camera
  range or, from farther than ``GOAL_ZONE`` hull lengths, up to that distance short of the
  goal (leaving at the first free metre led straight back into a U-shaped trap in the
  tests; looking all the way kept a vehicle whose slot lies by a rock going round that rock
  and away from it; looking short from nearer let a vehicle stopped by a hull by its slot
  leave at once, back into the same hull); give up after ``ESCAPE_MAX_LEGS`` legs or ``ESCAPE_MAX_D`` x d_e.
* **Detour** (:func:`detour`), a deviation from the paper's Strategy 1 (2), which switches
  a hampered vehicle to ADWCC loops where it stands: each loop is a full scan, and far from
  the slot the loops crawl (docs/performance.md measures it).  The hampered vehicle knows
  the obstacle points it saw and its dead-reckoned goal (plan position + odometry), so it
  goes *around* the obstacle (the escape above) and resumes its straight leg by dead
  reckoning, as an unhampered vehicle does; ADWCC loops take over only near the goal
  (within ``NEAR_GOAL`` x clearance) or when the detours fail (``DETOUR_MAX`` tries).
"""

from __future__ import annotations

from collections.abc import Generator

import numpy as np

from shoal import wire

from .primitives import Move, MoveResult, Request, Snap, Turn, corridor_blocked, heading_of, unit
from .scan import frame_points

ESCAPE_MAX_LEGS = 16
ESCAPE_MAX_D = 4.0  # x d_e
ESCAPE_TURN_DEG = 30.0
ESCAPE_TURN_TRIES = 6
DETOUR_MAX = 4
NEAR_GOAL = 1.5  # x clearance: hampered closer than this to the goal -> ADWCC loops
GOAL_ZONE = 2.0  # x hull length: the escape's "way to the goal clear" stops this short of it


def _tangent(obst: np.ndarray, side: int) -> np.ndarray | None:
    if not len(obst):
        return None
    p = obst[int(np.argmin(np.hypot(obst[:, 0], obst[:, 1])))]
    n = p / max(np.hypot(*p), 1e-9)
    return side * np.array([-n[1], n[0]])


def escape(ctx, obstacles, goal: np.ndarray, count: bool = True
           ) -> Generator[Request, object, bool]:
    """Follow the obstacle boundary (module doc); True if it left towards the goal.
    ``count``: an escape of a stuck loop (``ctx.escapes``) or a detour (``ctx.detours``)."""
    if count:
        ctx.escapes += 1
    else:
        ctx.detours += 1
    what = f"escape {ctx.escapes}" if count else f"detour {ctx.detours}"
    sc = ctx.sc
    obst = np.asarray(obstacles, dtype=float).reshape(-1, 2)
    goal = np.asarray(goal, dtype=float)
    t_ccw = _tangent(obst, +1)
    if t_ccw is None:  # blocked by something unseen: sidestep at right angles to the goal
        t_ccw = np.array([-goal[1], goal[0]])
    side = 1 if float(t_ccw @ goal) >= float(-t_ccw @ goal) else -1
    tangent = side * t_ccw
    leg = max(0.5, min(1.0, sc.strategy.clearance_m))
    half, tip = ctx.half_width, sc.vehicle.length_m / 2
    travelled, budget = 0.0, ESCAPE_MAX_D * sc.pattern.d_e
    for _ in range(ESCAPE_MAX_LEGS):
        h = heading_of(tangent)
        for _ in range(ESCAPE_TURN_TRIES):
            yield Turn(h)
            f = yield Snap()
            pts = frame_points(f, ctx.me, ctx.hull_radius) \
                if isinstance(f, wire.CameraFrame) and f.ok else np.zeros((0, 2))
            obst = np.vstack([obst, pts])
            if not corridor_blocked(pts, h, leg + tip, half):
                break
            h = (h + side * ESCAPE_TURN_DEG) % 360.0
        res = yield Move(leg, h, ctx.watch(h, leg))
        moved = res.travelled_m if isinstance(res, MoveResult) else 0.0
        travelled += moved
        shift = unit(h) * moved
        obst, goal = obst - shift, goal - shift
        gh = heading_of(goal)
        yield Turn(gh)
        f = yield Snap()
        if isinstance(f, wire.CameraFrame) and f.ok:
            pts = frame_points(f, ctx.me, ctx.hull_radius)
            obst = np.vstack([obst, pts])
            # from beyond the goal's neighbourhood only up to it: a slot by a rock is
            # reached by the loops' blocked-slot rule, its rock must not keep the escape
            # going round and away; within it, all the way (a hull by the slot must be
            # gone round, not stopped at again and again)
            d, zone = float(np.hypot(*goal)), GOAL_ZONE * sc.vehicle.length_m
            look = min((d - zone if d > zone else d) + tip, sc.camera.range_m)
            if not corridor_blocked(pts, gh, look, half):
                ctx.log.append(f"{what}: way to the goal clear after {travelled:.1f} m")
                return True
        if travelled >= budget:
            break
        t = _tangent(obst, side)
        if t is not None:
            tangent = t
    ctx.log.append(f"{what}: budget spent")
    return False


def detour(ctx) -> Generator[Request, object, str]:
    """After a hampered transit: around the obstacle and on along the dead-reckoned leg.
    Returns "arrived" (at the dead-reckoned slot) or "near" (hand over to ADWCC loops)."""
    near = NEAR_GOAL * max(ctx.sc.strategy.clearance_m, ctx.sc.vehicle.length_m)
    for _ in range(DETOUR_MAX):
        goal = ctx.slot - ctx.position()
        if float(np.hypot(*goal)) < near:
            return "near"
        ok = yield from escape(ctx, ctx.last_obstacles, goal, count=False)
        if not ok:
            return "near"
        goal = ctx.slot - ctx.position()
        d, h = float(np.hypot(*goal)), heading_of(goal)
        if d < 1e-3:
            return "arrived"
        res = yield Move(d, h, ctx.watch(h, d))
        if isinstance(res, MoveResult) and res.state == "done" and not res.hampered:
            ctx.log.append(f"detour {ctx.detours}: leg resumed, at the dead-reckoned slot")
            return "arrived"
    return "near"
