"""Moving to the slot: transit (Strategy 1 (1)), the ADWCC loop (Alg. 2, Strategy 1 (2)),
the consensus baseline loop (docs/design.md §8); escapes and detours are in :mod:`.detour`, the
missions that chain them (the controllers ``hybrid`` and ``consensus``, the settle wait and
the baseline's hold) in :mod:`.controllers`.

All are generator procedures (see :mod:`.primitives`) driven by the machine.

* **Transit.**  ``Go(d, eta)`` along the planned leg, dead-reckoned by the autopilot.  Every
  frame taken while moving (the camera looks along the heading) is checked for obstacle
  points in the path corridor (half-width ``width/2 + CORRIDOR_MARGIN_M``) closer than
  ``strategy.clearance_m`` (and than what is left of the leg); such a frame, or the
  autopilot's ``blocked``, makes the vehicle *hampered*: it stops and, with
  ``strategy.hampered = "adwcc"`` (the paper), switches to ADWCC loops; with ``"detour"``
  (default, a deviation: docs/performance.md) it first goes around what it saw and resumes
  the leg (:func:`.detour.detour`), looping only near the goal.
* **Hulls in the way** (a deviation: the paper watches obstacles only and has no dead
  hulls).  Every vehicle in a frame counts as the points of its outline
  (:func:`.scan.frame_points`) for every move's watch, the detour and the escape.  A
  transit stopped by the hull of a lower-id member not parked at its slot
  (:func:`moving_members`) gives way first (``GIVE_WAY_S``, ``GIVE_WAY_TRIES``) and then
  loops after the settle wait.  Before that, with ``strategy.crossing = "priority"``, the
  leg waits (or steps aside and waits) as the plan's schedule says
  (:func:`.rightofway.before_leg`: an order of the legs that meet, bounded waits).  In a loop, a hull whose vehicle holds no slot in the plan
  (a dead one) is an obstacle of eq. 6 (:func:`with_hulls`), never a neighbour.
* **ADWCC / consensus loop.**  scan -> vectors to perceived neighbours whose ord is in the
  plan -> ``update`` -> stop, or ``Go(|step|, angle(step))``.  Each vehicle loops on its own
  schedule (asynchronous).  Obstacle points of the scan are clustered (single linkage at the
  hull width: a gap the hull cannot pass is a wall) and each cluster enters eq. 6 as one
  obstacle ``d_io`` (its nearest point): the paper's ``e_io`` are obstacles, not pixels.
  Deviation: a step is capped at ``d_e`` (one pattern spacing) so that a wrong sighting can
  never send a vehicle far away in one loop.
* **Sector scans** (``strategy.loop_scan = "sector"``, default; a deviation from Alg. 2
  lines 4-6, which scan 24 frames every loop).  The vehicle keeps an estimate ``est`` of
  the vector to its slot (the last ``error`` of the update, minus the moves since; dead
  reckoning before the first loop), so it knows where the plan expects each neighbour:
  ``d*_ij + est``.  It takes frames only at the fewest headings whose field of view covers
  the ``SECTOR_TARGETS`` nearest expected neighbours in camera range and the direction it
  is about to move in (:func:`.scan.sector_headings`); a sector scan that sees fewer than
  ``min(2, targets)`` planned neighbours is followed by the full scan.
* **Sweeps** (``strategy.scan_motion = "sweep"``, default; a deviation): a loop's scan
  turns through its headings without stopping and takes frames all the way
  (:func:`.scan.scan`), instead of turn - report - frame at each heading.
* **Outliers** (``strategy.outliers = "reject"``, default; a deviation): neighbours whose
  error vector is far from the median of the others' are left out of the update
  (:func:`.estimate.inliers`) - a neighbour still moving, or a misread id.
* **Far steps** (``strategy.step = "estimate"``, default; a deviation).  eq. 6 moves at
  most half the error a loop (beta <= 0.5) and each loop costs a scan; while the undamped
  estimate ``error`` is longer than ``FAR_EPS`` x eps_tr the loop moves by it (plus the
  obstacle term) instead, and by eq. 6 nearer the slot, where noise dominates the estimate.
  The consensus baseline keeps its own step (uniform weights, ``k / (k + 1)`` of the mean
  error: already nearly undamped).
* **Blocked slot** (a deviation).  A slot the plan put on or next to a rock (TOLC knows
  only the rocks some scan saw, :mod:`.rocks`) is unreachable: the obstacle term of eq. 6 balances the pull, the
  undamped error never falls below ``eps_tr`` and the paper's loop would escape and come
  back forever.  When the estimated slot lies within ``2 r`` of an obstacle point the loop
  moves (undamped) to :func:`.estimate.free_goal`, the free spot nearest the slot on the way
  to it (the slot itself when the straight way keeps the standoff: the obstacle term, whose
  reach 2 r exceeds the standoff, would otherwise hold the vehicle off a reachable slot at
  an equilibrium short of ``eps_tr``), and stops when that move is below ``eps_tr``, made
  no new best error in ``STUCK_LOOPS`` loops, or was cut short by the obstacle: *arrived,
  slot blocked* (logged, ``ctx.slot_blocked``) - the last two only within ``2 r + 2
  standoff`` of the slot, where the free spot is: farther off, a cut move or no progress
  means something else in the way (a parked member, a neighbour and not an obstacle point,
  so the free goal does not know it), and the loop escapes (Fig. 7 seeds 37 and 87 used to
  stop 5.8 m off).  Moves of a loop are watched with a clearance of one hull
  length (not ``strategy.clearance_m``): the loop must be able to come close to a rock by
  its slot; the obstacle term keeps it off.
* **Mean stop** (``strategy.stop_rule = "mean"``, default; a deviation).  The bounded rule
  (docs/adwcc.md) needs one loop's undamped estimate below ``eps_tr``; with +-10 % image
  noise a loop's estimate jitters by about that much, so the loop could run on at its noise
  floor.  "mean" also stops when the mean of the last ``estimate.FIX_LOOPS`` (>= 2)
  estimates, each carried along by the (small) moves since, is below ``eps_tr`` and the
  latest alone below ``MEAN_LAST`` x eps_tr (:class:`.estimate.Fixes`; two estimates
  pointing different ways average to little when the neighbours moved in between).
* **No progress.**  The loop is *stuck* when two consecutive moves were cut short (blocked
  or hampered before half the step), or when, with an obstacle within ``2 clearance``, a
  slot not blocked and the estimate longer than ``FAR_EPS`` x eps_tr, the error estimate
  ``|error|`` made no new best (by 10 %) in ``STUCK_LOOPS`` loops, or when, with an obstacle near, steps longer than ``2 eps_tr``
  flipped direction back and forth twice (shorter ones are the noise floor; in open water a
  flip is noise too, and following a boundary could not help).  Then it *escapes*
  (:func:`.detour.escape`) and resumes the loop.
* **Settle** (``strategy.settle = "adwcc"``, default; a deviation).  In the paper
  an unhampered vehicle ends at its dead-reckoned slot, carrying its movement error
  (``noise.move``: +-10 % of the leg).  With settle it runs the ADWCC loop too, once every
  member near its slot should have ended its leg (:func:`transit_all_s`, from the plan's
  legs), so the neighbours it measures are where they will stay.
* **Formation-wide stop of the baseline** (``strategy.consensus_stop = "formation"``,
  default; #15).  The consensus loop's stop is local: a vehicle stops when the neighbours it
  sees agree, and with ``"early"`` (shoal before #15) that ends its mission, so a vehicle
  that stopped early (the root after two loops, Table 1 seed 9) is left behind by the
  neighbours that moved after it (64-158 % distance errors).  With ``"formation"`` a
  stopped vehicle reports *arrived* but keeps watching (:func:`hold`): every
  ``RECHECK_S`` it scans again, and when its undamped estimate is off by more than
  ``RESUME_EPS`` x eps_tr it loops again.  The run ends when every vehicle reports arrived,
  i.e. when each one's latest check is within its stop test: the stop is formation-wide,
  so the baseline's time and accuracy compare with the hybrid's (whose vehicles stop once
  all legs near them should be over, the settle wait).  ``RESUME_EPS`` above 1 keeps the
  noise floor of a single scan (+-10 % of d_e) from restarting a stopped vehicle.
* After ``strategy.max_loops`` loops without stopping the vehicle gives up (reported).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, field

import numpy as np

from shoal import policy, wire
from shoal.graphs import components, pairs_within
from shoal.policy import MEAN_LAST  # noqa: F401  (x eps_tr: the latest estimate of a mean stop)
from shoal.scenario import Scenario, eps_tr

from . import rightofway, routes
from .planning import Algorithms, EpochPlan
from .primitives import Move, MoveResult, Request, Wait, corridor_blocked, heading_of
from .scan import ScanResult, frame_points, hull_outline, scan, sector_headings

CORRIDOR_MARGIN_M = 0.25
SECTOR_TARGETS = 4
OUTLIER_FLOOR = 0.3  # x d_e: an e_ij closer than this to the median is never an outlier
SETTLE_SPEED = 0.9  # x max_speed: the pace of a leg assumed by the settle wait
SETTLE_MARGIN_S = 2.0
FAR_EPS = 3.0  # x eps_tr: beyond, strategy.step "estimate" moves by the undamped estimate
SECTOR_RANGE = 0.8  # x camera range: neighbours expected farther are not aimed at
GIVE_WAY_S = 3.0  # s: a transit stopped by a member's hull waits this long (x 1 .. 1.75)
GIVE_WAY_TRIES = 3
PARKED = 0.3  # x d_e: a member seen this close to its slot counts as parked there
RECHECK_S = 5.0  # s: a stopped consensus vehicle scans again this often ("formation" stop)
RESUME_EPS = FAR_EPS  # x eps_tr: ... and loops again when its estimate is off by more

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
    detours: int = 0
    hull_stops: int = 0  # moves stopped by a hull (not a rock) in the corridor
    member_stops: int = 0  # ... by a member's hull (most likely still on its leg)
    frames: int = 0  # camera frames of the loops' scans
    hampered: bool = False
    gave_up: bool = False
    slot_blocked: bool = False
    last_error: float | None = None
    last_obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    log: list[str] = field(default_factory=list)
    failure: str = ""  # why a plugin controller's mission failed (shoal.plugins.guarded)
    #: what the heartbeats said of the members' plans and legs (shoal.vehicle.legclock);
    #: None: not known (benches, controller tests)
    peers: object | None = None
    #: strategy.transit = "closed": the leg's sightings (shoal.vehicle.closedloop.LegFix),
    #: set by the controller for the leg only
    fix: object | None = None

    @property
    def half_width(self) -> float:
        return self.sc.vehicle.width_m / 2 + CORRIDOR_MARGIN_M

    @property
    def hull_radius(self) -> float:
        """A seen hull as a disk: half its diagonal (its heading is not in a detection)."""
        return 0.5 * math.hypot(self.sc.vehicle.length_m, self.sc.vehicle.width_m)

    @property
    def slot(self) -> np.ndarray:
        return np.asarray(self.plan.slot[self.me], dtype=float)

    def watch(self, heading: float, total: float, clear: float | None = None
              ) -> Callable[[wire.CameraFrame, float], bool]:
        """The hamper watch of a move; keeps the obstacle points that stopped it (and,
        during a closed-loop leg, lets ``fix`` see every frame first)."""
        w = hamper_watch(self, heading, total, clear)
        return w if self.fix is None else self.fix.wrap(w)


def obstacle_vectors(points, link: float) -> np.ndarray:
    """One vector per obstacle: cluster points (single linkage at ``link``), keep each
    cluster's nearest point (numpy, shoal.graphs: no scipy in a vehicle process)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) <= 1:
        return p
    pairs = pairs_within(p, link)
    _, lab = components(len(p), pairs[:, 0], pairs[:, 1])
    d = np.hypot(p[:, 0], p[:, 1])
    order = np.lexsort((d, lab))
    first = np.r_[True, lab[order][1:] != lab[order][:-1]]
    return p[order[first]]


def hamper_watch(ctx: MotionContext, heading: float, total: float, clear: float | None = None
                 ) -> Callable[[wire.CameraFrame, float], bool]:
    """A Move watch: an obstacle or a hull (any vehicle's, member or not: its outline,
    :func:`.scan.frame_points`) in the corridor closer than ``clear`` (default the
    clearance; and than the rest of the leg plus half a hull).  The frame's points are kept
    in ``ctx.last_obstacles`` (for a detour)."""
    clear = ctx.sc.strategy.clearance_m if clear is None else clear
    half = ctx.half_width
    tip = ctx.sc.vehicle.length_m / 2

    def watch(frame: wire.CameraFrame, travelled: float) -> bool:
        if not frame.ok or not (frame.obstacles or frame.neighbours):
            return False
        ahead = min(clear, max(0.0, total - travelled) + tip)
        pts = frame_points(frame, ctx.me, ctx.hull_radius)
        hit = corridor_blocked(pts, heading, ahead, half)
        if hit:
            ctx.last_obstacles = pts
            if not corridor_blocked(frame.obstacles, heading, ahead, half):
                ctx.hull_stops += 1
                ctx.log.append(f"a hull in the corridor after {travelled:.2f} m")
                mates = hull_outline(moving_members(ctx, frame), ctx.hull_radius)
                ctx.member_stops += corridor_blocked(mates, heading, ahead, half)
        return hit
    return watch


def moving_members(ctx: MotionContext, frame: wire.CameraFrame) -> list[tuple[float, float]]:
    """Members with a lower id (right of way: two vehicles must not both wait for the
    other) seen in ``frame`` that are not parked at their slots (farther than ``PARKED`` x
    d_e from where the plan puts them, as seen from the dead-reckoned position): most likely
    on their legs, worth giving way to.  A parked one will not move, and a higher id gives
    way itself: go round."""
    pos = ctx.position()
    out = []
    for d in frame.neighbours:
        if d.id < ctx.me and d.id in ctx.plan.slot:
            sx, sy = ctx.plan.slot[d.id]
            if math.hypot(d.x - (sx - pos[0]), d.y - (sy - pos[1])) > PARKED * ctx.sc.pattern.d_e:
                out.append((d.x, d.y))
    return out


def transit(ctx: MotionContext) -> Proc:
    """Strategy 1 (1): along the planned leg; 'arrived' or 'hampered'.  Stopped by a
    member's hull alone (a member with a lower id on its own leg, :func:`moving_members`),
    the vehicle gives way: waits ``GIVE_WAY_S`` (x 1 .. 1.75 by id) and goes on to its dead-reckoned slot, up to ``GIVE_WAY_TRIES`` times;
    within ``eps_tr`` of it, it has arrived (the settle loop corrects the rest)."""
    ctx.set_phase("transit")
    d, eta = ctx.plan.legs[ctx.me]
    if d <= 1e-6:
        return "arrived"
    moved = yield from rightofway.before_leg(ctx)  # the plan's order, waits, side steps
    reached, res = yield from routes.along(ctx)  # waypoints around known rocks (routes.py)
    if res is not None:
        ctx.hampered = True
        ctx.log.append(f"hampered on the route after {getattr(res, 'travelled_m', 0.0):.2f} m")
        return "hampered"
    if reached or moved:  # the last leg (of the route), from the dead-reckoned position
        goal = ctx.slot - ctx.position()
        d, eta = float(np.hypot(*goal)), heading_of(goal)
    for attempt in range(GIVE_WAY_TRIES + 1):
        stops = ctx.member_stops
        res = yield Move(d, eta, ctx.watch(eta, d))
        if isinstance(res, MoveResult) and res.state == "done" and not res.hampered:
            return "arrived"
        if ctx.member_stops == stops or attempt == GIVE_WAY_TRIES:
            break
        yield Wait(GIVE_WAY_S * (1.0 + 0.25 * (ctx.me % 4)))
        goal = ctx.slot - ctx.position()
        d, eta = float(np.hypot(*goal)), heading_of(goal)
        ctx.log.append(f"gave way to a member, {d:.2f} m to go")
        if d < eps_tr(ctx.sc):  # as close as a loop would stop: the settle loop takes over
            return "arrived"
    ctx.hampered = True
    ctx.log.append(f"hampered after {getattr(res, 'travelled_m', 0.0):.2f} m")
    return "hampered"


def _measure(ctx: MotionContext, s: ScanResult) -> dict[int, tuple[float, float]]:
    ords = ctx.plan.ord_of
    return {ords[j]: p for j, p in s.neighbours.items() if j in ords and j != ctx.me}


def with_hulls(ctx: MotionContext, s: ScanResult) -> np.ndarray:
    """The scan's obstacle points plus the outline of every hull seen that holds no slot
    in the plan (a dead vehicle's): eq. 6 counts it as an obstacle ``e_io``, not as a
    neighbour ``e_ij`` (a deviation: the paper has no such hulls)."""
    others = [p for j, p in sorted(s.neighbours.items())
              if j not in ctx.plan.ord_of and j != ctx.me]
    if not others:
        return s.obstacles
    return np.vstack([s.obstacles, hull_outline(others, ctx.hull_radius)])


def loop_scan(ctx: MotionContext, valid, expected: dict, est: np.ndarray | None
              ) -> Generator[object, object, ScanResult]:
    """The scan of one loop: 24 frames, or (``loop_scan = "sector"`` and an estimate of the
    way to the slot) the sectors of the expected neighbours, completed by the full scan
    when it sees too few of them (module doc)."""
    sc, pol = ctx.sc, policy.of(ctx.sc)
    sweep = pol.sweep
    if pol.sector_scan and est is not None:
        exp = np.asarray(list(expected.values()), dtype=float).reshape(-1, 2) + est
        d = np.hypot(exp[:, 0], exp[:, 1])
        ok = (d > sc.camera.min_range_m + 0.3) & (d < SECTOR_RANGE * sc.camera.range_m)
        pick = np.flatnonzero(ok)[np.argsort(d[ok])][:SECTOR_TARGETS]
        aims = [heading_of(v) for v in exp[pick]]
        if float(np.hypot(*est)) > eps_tr(sc):
            aims.append(heading_of(est))
        if len(pick):
            h0 = ctx.compass()
            hs = sector_headings(aims, sc.camera.hfov_deg, h0)
            s = yield from scan(ctx.me, valid, h0, heads=hs, sweep=sweep)
            ctx.frames += len(hs)
            ctx.log.append(f"loop {ctx.loops}: sector scan of {len(hs)} frames "
                           f"{[round(h) for h in hs]} from {h0:.0f}")
            if len(_measure(ctx, s)) >= min(2, len(pick)):
                return s
            ctx.log.append(f"loop {ctx.loops}: sector scan saw {len(s.neighbours)}, full scan")
    s = yield from scan(ctx.me, valid, ctx.compass(), sweep=sweep)
    ctx.frames += s.frames_ok + s.retries if sweep else 24
    return s
