"""Right of way between legs that meet (issue #14 item 3; a deviation: the paper's legs
ignore each other, Alg. 1 line 13).

With ``strategy.crossing = "priority"`` every member derives, from the agreed plan alone
(starts, slots, ords, known rocks: the same at every member), a *schedule*: for each
member a start delay and, if waiting where it is cannot keep it clear, a side-step point
to wait at.  Prioritised planning in space-time (Erdmann and Lozano-Perez's scheme):

1. **Order.**  Member ``i`` must go before ``j`` when ``j``'s slot lies on ``i``'s leg
   (``j`` would park in the way) or ``i``'s start lies on ``j``'s leg (``i`` would sit in
   the way); within ``sep`` (below) of it.  The order is Kahn's topological order of these
   edges, ties and cycles (a head-on swap) broken by the lower ord.
2. **Occupancy.**  A vehicle on its leg is somewhere between the progress it makes at
   full speed and at ``SLOW`` x full speed after a half turn at every corner, with
   ``SKEW_S`` of plan-time skew either way; it sits at its start before it goes and at its
   slot after.  Two vehicles *meet* if at some time (sampled every ``STEP_S``) the parts
   of their legs they may occupy come within ``sep`` = the hull diagonal (hull contact)
   + ``SEP_MARGIN_M`` + the dead-reckoning error ``noise.move_frac`` x the mean distance the
   two have gone.
3. **Schedule.**  In that order, each member takes the first of: go now; go after a delay
   (:data:`DELAYS`, up to ``MAX_DELAY_S``); step aside (``SIDESTEP`` x sep off its
   leg, either side) at once and go from there after a delay - the first that meets no
   member placed before it.  None: go now (today's rule; the reactive give-way of
   :mod:`.motion` is the safety net, and the member is counted ``unresolved``).

**Why it ends.**  A member's delay is a number computed once from the plan, bounded by
``MAX_DELAY_S`` (plus one side step): nobody waits *for an event*, so no wait can last
for ever, and nobody waits for a member placed after it - the first member never waits,
and the wait relation follows the order, a chain without cycles.  The reactive give-way
underneath is bounded too (``GIVE_WAY_TRIES``).  Deterministic: a pure function of the
plan (sorted ids, ords, exact arithmetic on the plan's numbers).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from shoal import policy

from . import routes
from .primitives import Move, MoveResult, Wait, heading_of

SEP_MARGIN_M = 0.6  # water kept between two hulls beyond contact (m)
SLOW = 0.8  # x max_speed: the slowest pace assumed on a leg
SKEW_S = 2.0  # s: members start their legs this far apart (commit times differ)
STEP_S = 0.25  # s: time samples of the occupancy test
SAMPLE_M = 0.2  # m: arc-length samples of a leg
MAX_DELAY_S = 90.0
#: the start delays tried (s): every second up to MAX_DELAY_S.  (Tried: every second to
#: 10 s, then 20 % apart - 4 x less CPU, but longer waits and 4 hull contacts above 0.3 m/s
#: on the reduced clutter grid where this grid had none.)
DELAYS = tuple(float(k) for k in range(int(MAX_DELAY_S) + 1))
BASE_POLL_S = 1.0  # s: how often a wait counted from a member's plan looks again
SIDESTEP = (1.5, 2.5, 3.5)  # x sep: how far off its leg a member steps aside


@dataclass(frozen=True)
class Turn:
    """One member's share of the schedule: wait ``wait_s`` after the plan (at ``via``, a
    side-step point, if any) before the leg; ``rank`` in the order (0 never waits);
    ``after``: the members placed before it whose legs pass near its own (their start is
    its time base, :func:`start_base`)."""

    rank: int
    wait_s: float = 0.0
    via: tuple[float, float] | None = None
    unresolved: bool = False
    after: tuple[int, ...] = ()


@dataclass
class _Leg:
    pts: np.ndarray  # arc samples (k, 2)
    s: np.ndarray  # their arc lengths
    hold: float  # arc length of the side-step point (0: none)
    wait: float
    corners: int

    def window(self, t: np.ndarray, v: float, turn: float, wait=None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Least and most arc length reached at times ``t`` (module doc, 2.), for start
        delay ``wait`` (default: the leg's own; an array broadcasts against ``t``)."""
        wait = self.wait if wait is None else wait
        end, lo_v = self.s[-1], SLOW * v
        hi = np.minimum(v * (t + SKEW_S), self.hold)
        lo = np.clip(lo_v * (t - SKEW_S - turn), 0.0, self.hold)
        after = t + SKEW_S >= wait
        hi = np.where(after, np.minimum(end, self.hold + v * np.maximum(t + SKEW_S - wait, 0)),
                      hi)
        late = t - SKEW_S - wait - turn * (self.corners + 1)
        lo = np.where(late > 0, np.minimum(end, self.hold + lo_v * np.maximum(late, 0)), lo)
        return lo, hi

    def done_by(self, v: float, turn: float, wait=None) -> float:
        wait = self.wait if wait is None else wait
        return wait + SKEW_S + turn * (self.corners + 1) + (self.s[-1] - self.hold) / (SLOW * v)


def _sampled(way: Sequence) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(way, dtype=float).reshape(-1, 2)
    seg = np.hypot(*np.diff(p, axis=0).T) if len(p) > 1 else np.zeros(0)
    pts, s, acc = [p[0]], [0.0], 0.0
    for a, b, d in zip(p[:-1], p[1:], seg, strict=True):
        n = max(1, math.ceil(d / SAMPLE_M))
        u = np.arange(1, n + 1) / n
        pts.extend(a + u[:, None] * (b - a))
        s.extend(acc + u * d)
        acc += d
    return np.asarray(pts), np.asarray(s)


class _Sched:
    def __init__(self, sc, ways: Mapping[int, list]):
        v = sc.vehicle
        self.v, self.turn = v.max_speed, 180.0 / v.yaw_rate_deg_s
        self.sep = math.hypot(v.length_m, v.width_m) + SEP_MARGIN_M
        self.frac = sc.noise.move_frac
        self.ways = ways

    def leg(self, way: list, hold: float = 0.0, wait: float = 0.0) -> _Leg:
        pts, s = _sampled(way)
        return _Leg(pts, s, hold, wait, max(0, len(way) - 2))

    def close(self, a: _Leg, b: _Leg) -> np.ndarray:
        """Summed-area table of 'sample a_k within sep of sample b_l'."""
        d = np.hypot(a.pts[:, None, 0] - b.pts[None, :, 0], a.pts[:, None, 1] - b.pts[None, :, 1])
        near = d < self.sep + 0.5 * self.frac * (a.s[:, None] + b.s[None, :])
        return np.pad(near.cumsum(0).cumsum(1), ((1, 0), (1, 0)))

    def blocked(self, a: _Leg, waits: np.ndarray, b: _Leg, sat: np.ndarray) -> np.ndarray:
        """Whether ``a``, with each start delay of ``waits``, meets ``b`` (module doc, 2.), all
        delays at once: per delay the time samples ``t < t_end`` every ``STEP_S``, the
        parts of both legs occupied then, and a hit in the summed-area table ``sat``.
        tests/vehicle/test_rightofway.py checks it against one delay at a time (the
        earlier code).  One delay at a time, the schedule cost ~4 s of CPU at 31 members."""
        t_end = np.maximum(a.done_by(self.v, self.turn, waits), b.done_by(self.v, self.turn)) \
            + STEP_S
        t = np.arange(0.0, float(t_end.max()), STEP_S)
        b0, b1 = (np.searchsorted(b.s, x, side=sd) for x, sd in
                  zip(b.window(t, self.v, self.turn), ("left", "right"), strict=True))
        b1 = np.maximum(b1, b0 + 1)
        a0, a1 = (np.searchsorted(a.s, x, side=sd) for x, sd in
                  zip(a.window(t[None, :], self.v, self.turn, waits[:, None]),
                      ("left", "right"), strict=True))
        a1 = np.maximum(a1, a0 + 1)
        hits = sat[a1, b1] - sat[a0, b1] - sat[a1, b0] + sat[a0, b0]
        return np.any((hits > 0) & (t[None, :] < t_end[:, None]), axis=1)


def order(plan, ways: Mapping[int, list], sep: float) -> list[int]:
    """Kahn's order of 'must go first' (module doc, 1.); ties and cycles by the lower ord."""
    ids = sorted(ways, key=lambda v: (plan.ord_of[v], v))
    seg = {v: _sampled(ways[v])[0] for v in ids}

    def on(p, v) -> bool:
        return bool(np.min(np.hypot(*(seg[v] - np.asarray(p, dtype=float)).T)) < sep)
    before = {v: set() for v in ids}  # before[j]: who must go before j
    for i in ids:
        for j in ids:
            if i != j and (on(ways[j][-1], i) or on(ways[i][0], j)):
                before[j].add(i)
    out, left = [], list(ids)
    while left:
        free = [v for v in left if not (before[v] & set(left))]
        pick = free[0] if free else left[0]
        out.append(pick)
        left.remove(pick)
    return out


def _options(s: _Sched, way: list):
    """Candidate (side-step point, path, hold, wait) of one member in the order they are
    tried (module doc, 3.); one path for many waits, so its geometry is computed once."""
    yield None, way, 0.0, DELAYS
    a, b = np.asarray(way[0], dtype=float), np.asarray(way[1], dtype=float)
    u = (b - a) / max(float(np.hypot(*(b - a))), 1e-9)
    for f in SIDESTEP:
        for side in (1.0, -1.0):
            q = a + side * f * s.sep * np.array([-u[1], u[0]])
            hold = float(np.hypot(*(q - a)))
            first = hold / (SLOW * s.v) + s.turn + 2 * SKEW_S
            yield (float(q[0]), float(q[1])), [a, q, *way[1:]], hold, \
                tuple(first + w for w in DELAYS)


def _first_clear(s: _Sched, way: list, near: list[_Leg]):
    """(side-step point, leg) of the first option that meets no leg of ``near``, or None."""
    for via, path, hold, waits in _options(s, way):
        base = s.leg(path, hold, 0.0)
        sats = [s.close(base, p) for p in near]  # the geometry: the same for every delay
        for lo, hi in _CHUNKS:  # the delays in growing chunks: most legs need none
            w = np.asarray(waits[lo:hi], dtype=float)
            open_ = np.ones(len(w), bool)  # delays not yet seen to meet a leg of ``near``
            for p, sat in zip(near, sats, strict=True):
                open_[open_] = ~s.blocked(base, w[open_], p, sat)
                if not open_.any():
                    break
            if open_.any():
                return via, _Leg(base.pts, base.s, hold, float(w[np.argmax(open_)]),
                                 base.corners)
    return None


#: the slices of the delays tried together by :func:`_first_clear`
_CHUNKS = ((0, 1), (1, 8), (8, 32), (32, len(DELAYS)))


def schedule(plan, sc, clearance: float) -> dict[int, Turn]:
    """Every member's :class:`Turn` (module doc); memoised on the plan's numbers."""
    key = (tuple(sorted(plan.positions.items())), tuple(sorted(plan.slot.items())),
           tuple(sorted(plan.ord_of.items())), plan.reef, sc.vehicle, sc.noise, clearance)
    hit = _memo.get(key)
    if hit is None:
        hit = _memo[key] = _schedule(plan, sc, clearance)
        if len(_memo) > 8:
            _memo.popitem(last=False)
    return hit


_memo: OrderedDict = OrderedDict()


def _ways(plan, sc, clearance: float) -> dict[int, list]:
    out = {}
    for v in sorted(plan.slot):
        a = tuple(map(float, plan.positions[v]))
        goal = tuple(map(float, plan.slot[v]))
        way = routes.route(a, goal, plan.reef, clearance) \
            if policy.of(sc).around_rocks and plan.reef else [goal]
        out[v] = [a, *[tuple(map(float, w)) for w in way]]
    return out


def _schedule(plan, sc, clearance: float) -> dict[int, Turn]:
    ways = _ways(plan, sc, clearance)
    s = _Sched(sc, ways)
    placed: list[tuple[int, _Leg]] = []
    out: dict[int, Turn] = {}
    for rank, v in enumerate(order(plan, ways, s.sep)):
        near = [(j, p) for j, p in placed if _reach(s, ways[v], p)]
        after = tuple(sorted(j for j, _ in near))
        pick = _first_clear(s, ways[v], [p for _, p in near]) if near \
            else (None, s.leg(ways[v]))
        if pick is None:
            out[v] = Turn(rank, unresolved=True, after=after)
            placed.append((v, s.leg(ways[v])))
            continue
        via, c = pick
        out[v] = Turn(rank, c.wait, via, after=after)
        placed.append((v, c))
    return out


def _reach(s: _Sched, way: list, p: _Leg) -> bool:
    """Whether leg ``p`` passes anywhere near ``way`` or a side step of it (a cheap bound)."""
    pts = _sampled(way)[0]
    reach = s.sep * (1 + max(SIDESTEP)) + s.frac * (p.s[-1] + _sampled(way)[1][-1])
    return bool(np.min(np.hypot(pts[:, None, 0] - p.pts[None, :, 0],
                                pts[:, None, 1] - p.pts[None, :, 1])) < reach)


def schedule_of(ctx) -> dict[int, Turn]:
    """The schedule of the vehicle's plan (:func:`schedule`); empty without the switch or
    with a single member."""
    if not policy.of(ctx.sc).crossing_priority or len(ctx.plan.slot) < 2:
        return {}
    return schedule(ctx.plan, ctx.sc, routes.route_clearance(ctx))


def before_leg(ctx):
    """The transit's hook (a generator procedure): step aside and wait as the schedule
    says; True if the vehicle moved (its leg then starts from where it is)."""
    sch = schedule_of(ctx)
    if not sch:
        return False
    t0 = yield Wait(0.0)
    turn = sch[ctx.me]
    moved = False
    if turn.via is not None:
        vec = np.asarray(turn.via) - ctx.position()
        d = float(np.hypot(*vec))
        ctx.log.append(f"right of way: rank {turn.rank}, step aside {d:.2f} m")
        res = yield Move(d, heading_of(vec), ctx.watch(heading_of(vec), d))
        moved = True
        if not (isinstance(res, MoveResult) and res.state == "done"):
            ctx.log.append("right of way: the side step was stopped")
    cap = t0 + turn.wait_s + ctx.sc.strategy.lost_after_s
    logged = False
    while True:
        now = yield Wait(0.0)
        due = min(start_base(ctx, turn, t0) + turn.wait_s, cap)
        if due <= now + 1e-9:
            return moved
        if not logged:
            ctx.log.append(f"right of way: rank {turn.rank}, wait {due - now:.1f} s")
            logged = True
        yield Wait(min(due - now, BASE_POLL_S))


def start_base(ctx, turn: Turn, t0: float) -> float:
    """The time a member's schedule counts from: its own plan ``t0``, or later when a
    member placed before it with a leg near its own planned later, as heard (the peers'
    clock, :class:`shoal.vehicle.legclock.LegClock`: its least upper bound of each plan
    time; a member not heard planning counts as ``t0``, so no wait hangs on news that may
    not come).  The schedule's model lets the members start within ``SKEW_S`` of each
    other; with ``strategy.commit = "complete"`` the plans spread over the sharing tail,
    and a delay counted from the own plan alone let a later-planning member ranked first
    meet the waiting one (tests/vehicle/test_swarm.py's lost-peer case, seed 3).  Bounded:
    :func:`before_leg` waits at most ``lost_after_s`` past the own bound.

    Only when the plans may spread (``commit = "complete"``, :func:`spread`): under
    ``"agreed"`` every member plans within a frame of the others (the schedule's
    ``SKEW_S`` is the model there), and a heard plan time without its age (``settle_wait =
    "own"``) is the time the heartbeat was *received*, so counting from it added a wait of
    up to one heartbeat period for nothing."""
    peers = getattr(ctx, "peers", None)
    if peers is None or not turn.after or not spread(ctx):
        return t0
    return max(t0, peers.latest_plan(turn.after, t0))


def spread(ctx) -> bool:
    """Whether the members' plans may spread over the sharing tail (``strategy.commit =
    "complete"``): then the right-of-way waits count from the heard plans (:func:`start_base`,
    :func:`afters`)."""
    return policy.of(ctx.sc).commit_complete


def afters(ctx) -> dict[int, tuple[int, ...]]:
    """Each member's :attr:`Turn.after` (whose plans its wait counts from); empty without
    the switch, or when the plans do not spread (:func:`spread`: each wait then counts from
    its own plan, as :func:`start_base`)."""
    if not spread(ctx):
        return {}
    return {j: t.after for j, t in schedule_of(ctx).items()}


def extra_s(ctx) -> dict[int, float]:
    """How much later than its plain leg each member ends (its wait and side step), for
    the settle wait; empty without the switch."""
    sch = schedule_of(ctx)
    v = ctx.sc.vehicle.max_speed
    return {j: t.wait_s + (2 * math.dist(t.via, ctx.plan.positions[j]) / v
                           if t.via is not None else 0.0) for j, t in sch.items()}
