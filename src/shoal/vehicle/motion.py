"""Moving to the slot: transit (Strategy 1 (1)), the ADWCC loop (Alg. 2, Strategy 1 (2)),
the consensus baseline loop (DESIGN.md §8) and the escape from a loop that makes no progress.

All are generator procedures (see :mod:`.primitives`) driven by the machine.

* **Transit.**  ``Go(d, eta)`` along the planned leg, dead-reckoned by the autopilot.  Every
  frame taken while moving (the camera looks along the heading) is checked for obstacle
  points in the path corridor (half-width ``width/2 + CORRIDOR_MARGIN_M``) closer than
  ``strategy.clearance_m`` (and than what is left of the leg); such a frame, or the
  autopilot's ``blocked``, makes the vehicle *hampered*: it stops and switches to ADWCC.
* **ADWCC / consensus loop.**  scan -> vectors to perceived neighbours whose ord is in the
  plan -> ``update`` -> stop, or ``Go(|step|, angle(step))``.  Each vehicle loops on its own
  schedule (asynchronous).  Obstacle points of the scan are clustered (single linkage at the
  hull width: a gap the hull cannot pass is a wall) and each cluster enters eq. 6 as one
  obstacle ``d_io`` (its nearest point): the paper's ``e_io`` are obstacles, not pixels.
  Deviation: a step is capped at ``d_e`` (one pattern spacing) so that a wrong sighting can
  never send a vehicle far away in one loop.
* **No progress.**  The loop is *stuck* when two consecutive moves were cut short (blocked
  or hampered before half the step), or when, with an obstacle within ``2 clearance``, the
  error estimate ``|error|`` made no new best (by 10 %) in ``STUCK_LOOPS`` loops, or when
  the step direction flipped back and forth twice.  Then it *escapes*: follow the obstacle
  boundary (move along the tangent of the nearest obstacle point, keeping the obstacle on
  the same side, turning away from it when the way ahead is blocked) in short legs; after
  each leg look towards the goal and leave as soon as the corridor to the goal (up to the
  camera range) is clear - leaving at the first free metre would lead straight back into
  a concave trap; give up
  following after ``ESCAPE_MAX_LEGS`` legs or ``ESCAPE_MAX_D`` x d_e, then resume the loop.
* After ``strategy.max_loops`` loops without stopping the vehicle gives up (reported).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from shoal import wire
from shoal.scenario import Scenario, eps_tr

from .planning import Algorithms, EpochPlan
from .primitives import Move, MoveResult, Request, Snap, Turn, corridor_blocked, heading_of, unit
from .scan import ScanResult, scan

CORRIDOR_MARGIN_M = 0.25
STUCK_LOOPS = 3
STUCK_GAIN = 0.9
ESCAPE_MAX_LEGS = 16
ESCAPE_MAX_D = 4.0  # x d_e
ESCAPE_TURN_DEG = 30.0
ESCAPE_TURN_TRIES = 6

Proc = Generator[Request, object, str]


@dataclass
class MotionContext:
    """What a motion procedure may read and the counters it updates."""

    me: int
    plan: EpochPlan
    sc: Scenario
    algo: Algorithms
    compass: Callable[[], float]
    position: Callable[[], np.ndarray]  # dead-reckoned position, common frame
    set_phase: Callable[[str], None]
    loops: int = 0
    escapes: int = 0
    hampered: bool = False
    gave_up: bool = False
    last_error: float | None = None
    log: list[str] = field(default_factory=list)

    @property
    def half_width(self) -> float:
        return self.sc.vehicle.width_m / 2 + CORRIDOR_MARGIN_M

    @property
    def slot(self) -> np.ndarray:
        return np.asarray(self.plan.slot[self.me], dtype=float)


def obstacle_vectors(points, link: float) -> np.ndarray:
    """One vector per obstacle: cluster points (single linkage at ``link``), keep each
    cluster's nearest point (vectorised with a k-d tree)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) <= 1:
        return p
    pairs = cKDTree(p).query_pairs(link, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p),) * 2)
    _, lab = connected_components(g, directed=False)
    d = np.hypot(p[:, 0], p[:, 1])
    order = np.lexsort((d, lab))
    first = np.r_[True, lab[order][1:] != lab[order][:-1]]
    return p[order[first]]


def hamper_watch(ctx: MotionContext, heading: float, total: float
                 ) -> Callable[[wire.CameraFrame, float], bool]:
    """A Move watch: an obstacle in the corridor closer than the clearance (and than the
    rest of the leg plus half a hull)."""
    clear, half = ctx.sc.strategy.clearance_m, ctx.half_width
    tip = ctx.sc.vehicle.length_m / 2

    def watch(frame: wire.CameraFrame, travelled: float) -> bool:
        if not frame.ok or not frame.obstacles:
            return False
        ahead = min(clear, max(0.0, total - travelled) + tip)
        return corridor_blocked(frame.obstacles, heading, ahead, half)
    return watch


def transit(ctx: MotionContext) -> Proc:
    """Strategy 1 (1): along the planned leg; 'arrived' or 'hampered'."""
    ctx.set_phase("transit")
    d, eta = ctx.plan.legs[ctx.me]
    if d <= 1e-6:
        return "arrived"
    res = yield Move(d, eta, hamper_watch(ctx, eta, d))
    if isinstance(res, MoveResult) and res.state == "done" and not res.hampered:
        return "arrived"
    ctx.hampered = True
    ctx.log.append(f"hampered after {getattr(res, 'travelled_m', 0.0):.2f} m")
    return "hampered"


class Progress:
    """No-progress detection over the loops of one ADWCC run."""

    def __init__(self):
        self.best = math.inf
        self.since_best = 0
        self.short_moves = 0
        self.flips = 0
        self.last_step: np.ndarray | None = None

    def observe(self, err: float, step: np.ndarray, obstacle_near: bool) -> bool:
        if err < STUCK_GAIN * self.best:
            self.best, self.since_best = err, 0
        else:
            self.since_best += 1
        if self.last_step is not None and float(np.dot(unit(heading_of(step)),
                                                       unit(heading_of(self.last_step)))) < -0.7:
            self.flips += 1
        else:
            self.flips = 0
        self.last_step = step
        return (self.short_moves >= 2 or self.flips >= 2
                or (obstacle_near and self.since_best >= STUCK_LOOPS))

    def moved(self, res: MoveResult, commanded: float) -> None:
        short = res.state != "done" or res.hampered
        self.short_moves = self.short_moves + 1 if short and res.travelled_m < 0.5 * commanded \
            else 0

    def reset(self) -> None:
        self.__init__()


def _measure(ctx: MotionContext, s: ScanResult) -> dict[int, tuple[float, float]]:
    ords = ctx.plan.ord_of
    return {ords[j]: p for j, p in s.neighbours.items() if j in ords and j != ctx.me}


def control_loop(ctx: MotionContext, phase: str) -> Proc:
    """Alg. 2 (``phase`` "adwcc") or the consensus baseline (``phase`` "consensus")."""
    ctx.set_phase(phase)
    sc, me = ctx.sc, ctx.me
    update = ctx.algo.adwcc if phase == "adwcc" else ctx.algo.consensus
    expected = ctx.plan.expected(me)
    own_ord = ctx.plan.ord_of[me]
    eps, d_e, link = eps_tr(sc), sc.pattern.d_e, sc.vehicle.width_m
    valid = set(ctx.plan.ord_of)
    prog, e_hat = Progress(), None
    while ctx.loops < sc.strategy.max_loops:
        ctx.loops += 1
        s = yield from scan(me, valid, ctx.compass())
        obst = obstacle_vectors(s.obstacles, link)
        u = update(own_ord, _measure(ctx, s), expected, obst, e_hat, r=sc.vehicle.length_m,
                   q=sc.strategy.q, c=sc.strategy.c, eps_tr=eps, stop_rule=sc.strategy.stop_rule,
                   beta_mode=sc.strategy.beta)
        step, err = np.asarray(u.step, dtype=float), float(np.hypot(*u.error))
        if not u.neighbours:  # nobody of the plan in view: dead reckoning towards the slot
            step = ctx.slot - ctx.position()
            err = float(np.hypot(*step))
            if err < eps:
                ctx.log.append(f"loop {ctx.loops}: nobody in view, at the dead-reckoned slot")
                return "arrived"
        elif u.stop:
            ctx.last_error = err
            ctx.log.append(f"loop {ctx.loops}: stop, err {err:.3f} sees {list(u.neighbours)}")
            return "arrived"
        ctx.last_error = err
        ctx.log.append(f"loop {ctx.loops}: sees {list(u.neighbours)} err {err:.3f} "
                       f"step {float(np.hypot(*step)):.3f}")
        near = bool(len(obst)) and float(np.min(np.hypot(obst[:, 0], obst[:, 1]))) \
            < 2 * sc.strategy.clearance_m
        if prog.observe(err, step, near):
            goal = step / max(np.hypot(*step), 1e-9) * max(err, float(np.hypot(*step)))
            yield from escape(ctx, s.obstacles, goal)
            prog.reset()
            e_hat = None
            continue
        n = float(np.hypot(*step))
        if n > d_e:
            step, n = step * (d_e / n), d_e
        if n < 1e-3:
            continue
        e_hat = step
        h = heading_of(step)
        res = yield Move(n, h, hamper_watch(ctx, h, n))
        if isinstance(res, MoveResult):
            prog.moved(res, n)
    ctx.gave_up = True
    ctx.log.append(f"gave up after {ctx.loops} loops")
    return "gave_up"


def _tangent(obst: np.ndarray, side: int) -> np.ndarray | None:
    if not len(obst):
        return None
    p = obst[int(np.argmin(np.hypot(obst[:, 0], obst[:, 1])))]
    n = p / max(np.hypot(*p), 1e-9)
    return side * np.array([-n[1], n[0]])


def escape(ctx: MotionContext, obstacles, goal: np.ndarray) -> Generator[Request, object, bool]:
    """Follow the obstacle boundary (see module doc); True if it left towards the goal."""
    ctx.escapes += 1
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
            pts = f.obstacles if isinstance(f, wire.CameraFrame) and f.ok else ()
            obst = np.vstack([obst, np.asarray(pts, dtype=float).reshape(-1, 2)])
            if not corridor_blocked(pts, h, leg + tip, half):
                break
            h = (h + side * ESCAPE_TURN_DEG) % 360.0
        res = yield Move(leg, h, hamper_watch(ctx, h, leg))
        moved = res.travelled_m if isinstance(res, MoveResult) else 0.0
        travelled += moved
        shift = unit(h) * moved
        obst, goal = obst - shift, goal - shift
        gh = heading_of(goal)
        yield Turn(gh)
        f = yield Snap()
        if isinstance(f, wire.CameraFrame) and f.ok:
            obst = np.vstack([obst, np.asarray(f.obstacles, dtype=float).reshape(-1, 2)])
            look = min(float(np.hypot(*goal)) + tip, sc.camera.range_m)
            if not corridor_blocked(f.obstacles, gh, look, half):
                ctx.log.append(f"escape {ctx.escapes}: way to the goal clear after "
                               f"{travelled:.1f} m")
                return True
        if travelled >= budget:
            break
        t = _tangent(obst, side)
        if t is not None:
            tangent = t
    ctx.log.append("escape budget spent")
    return False


def mission(ctx: MotionContext) -> Proc:
    """From the plan to the end: hybrid = transit, then ADWCC if hampered; consensus =
    consensus loops from the start."""
    if ctx.sc.strategy.controller == "consensus":
        return (yield from control_loop(ctx, "consensus"))
    out = yield from transit(ctx)
    if out == "arrived":
        return out
    return (yield from control_loop(ctx, "adwcc"))
