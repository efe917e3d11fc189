"""Legs planned around the known rocks (issue #14; a deviation from Alg. 1 line 13).

The paper's leg is the straight line from a vehicle's position to its slot (``(d, eta)``),
and a vehicle whose leg runs into a rock is *hampered* and detours reactively
(:mod:`.detour`).  The agreed tables carry the rock points the scans saw
(:mod:`.rocks`), in the common frame of the plan, so a leg can avoid them before it starts:
:func:`route` is the shortest path from the start to the slot that keeps ``clearance`` off
every known rock point - a visibility graph over the buffered points (shapely: disks as
circumscribed octagons, so a polygon edge is never nearer a point than ``clearance``;
the octagons' corners on the rim of their union as the graph's nodes, an edge wherever
the segment enters no octagon, an STRtree for those queries), searched by A* (Euclidean
heuristic; an edge is tested only when its first end is expanded).  That is the exact shortest path
around the polygons, and within ``clearance / cos(22.5 deg) - clearance`` of the
shortest around the disks.

* No known rock within ``clearance`` of the straight leg: the route is the straight leg
  (the paper's leg, bit for bit; :func:`route` returns ``[goal]``).
* A rock (its points linked within :data:`ROCK_LINK_M`) with a point within
  :data:`START_ZONE_M` of the start, or whose octagon holds the goal (a vehicle spawned by
  a rock - Fig. 8 of the paper -, a slot the pose could not clear) does not count for the
  route: the reactive rules (hamper watch, detour, blocked slot) handle it, as before; the
  vehicle sees that rock itself, measured directly rather than through the tables.
* No route (the goal enclosed by known rocks): the straight leg.
* Only rock points that can matter are kept: within reach of the ellipse of paths at most
  ``DETOUR_FACTOR`` x the straight leg long.

Pure and deterministic: the same start, goal and points (any order: they are sorted) give
the same route, and a rigid motion of all of them moves the route with them (up to the
octagons' orientation, which is fixed to the frame: the route can differ by the bound
above).  The machine's transit follows the waypoints leg by leg (:func:`.motion.transit`);
reactive avoidance stays for what no one saw.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from shoal import policy
from shoal.graphs import components, pairs_within

from .detour import escape
from .primitives import Move, MoveResult, Wait, heading_of

#: routes at most this many times the straight leg are searched (longer: straight leg)
DETOUR_FACTOR = 2.5
#: segments per quarter circle of a buffered rock point (2: an octagon)
QUAD_SEGS = 2
#: rock points of a route this close to the start are the vehicle's own first view: that
#: rock is left to the reactive rules (the paper's Fig. 8 hampered start, measured there)
START_ZONE_M = 2.0
#: points of one rock: linked within this (m; shared points are one per 0.5 m cell)
ROCK_LINK_M = 1.0
#: a node this far outside the union (m), so a segment from it does not touch its polygon
NODE_EPS = 1e-6


def _near(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point to the segment a-b."""
    d = b - a
    dd = float(d @ d)
    u = np.clip(((points - a) @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(points))
    q = a + u[:, None] * d
    return np.hypot(*(points - q).T)


def relevant(points, start, goal, clearance: float) -> np.ndarray:
    """The rock points a route from ``start`` to ``goal`` must keep off (module doc),
    sorted (x, y) so the order of the input does not matter."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    a, b = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    if not len(p):
        return p
    far = np.hypot(*(p - a).T) + np.hypot(*(p - b).T)
    length = float(np.hypot(*(b - a)))
    keep = far <= DETOUR_FACTOR * length + 2 * clearance
    own = clearance / math.cos(math.pi / (4 * QUAD_SEGS)) + 2 * NODE_EPS  # an octagon's reach
    p = p[keep]
    if len(p):  # whole rocks (points linked within ROCK_LINK_M) by the start or the goal
        pairs = pairs_within(p, ROCK_LINK_M)
        _, lab = components(len(p), pairs[:, 0], pairs[:, 1])
        by = (np.hypot(*(p - a).T) < max(START_ZONE_M, own)) | (np.hypot(*(p - b).T) < own)
        p = p[~np.isin(lab, np.unique(lab[by]))]
    return p[np.lexsort((p[:, 1], p[:, 0]))]


def _search(nodes: np.ndarray, blocked, limit: float) -> list[int] | None:
    """A* from node 0 to node 1 over the visibility graph of ``nodes``; an edge's visibility
    is asked only when its first end is expanded (``blocked(i, js)`` -> bool per j).  Ties
    go to the lower node index, so the result depends on the nodes alone."""
    n = len(nodes)
    goal = nodes[1]
    h = np.hypot(*(nodes - goal).T)
    dist = np.full(n, math.inf)
    prev = np.full(n, -1)
    done = np.zeros(n, dtype=bool)
    dist[0] = 0.0
    heap = [(float(h[0]), 0)]
    while heap:
        _, i = heapq.heappop(heap)
        if done[i]:
            continue
        done[i] = True
        if i == 1:
            break
        js = np.flatnonzero(~done)
        w = np.hypot(*(nodes[js] - nodes[i]).T)
        near = dist[i] + w + h[js] <= limit
        js, w = js[near], w[near]
        if not len(js):
            continue
        free = ~blocked(i, js)
        js, w = js[free], w[free]
        better = dist[i] + w < dist[js] - 1e-12
        for j, d in zip(js[better].tolist(), (dist[i] + w[better]).tolist(), strict=True):
            dist[j], prev[j] = d, i
            heapq.heappush(heap, (d + float(h[j]), j))
    if not math.isfinite(dist[1]):
        return None
    path, i = [], 1
    while i != 0:
        path.append(int(i))
        i = prev[i]
    return path[::-1]


def route(start, goal, points, clearance: float) -> list[tuple[float, float]]:
    """Waypoints from ``start`` to ``goal`` (the last one), clear of ``points`` by
    ``clearance`` (module doc); ``[goal]`` for the straight leg."""
    import shapely

    a, b = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    straight = [(float(b[0]), float(b[1]))]
    p = relevant(points, a, b, clearance)
    if not len(p) or _near(p, a, b).min() >= clearance or np.hypot(*(b - a)) < 1e-9:
        return straight
    radius = clearance / math.cos(math.pi / (4 * QUAD_SEGS)) + NODE_EPS
    centres = shapely.points(p)
    tree = shapely.STRtree(shapely.buffer(centres, radius - NODE_EPS, quad_segs=QUAD_SEGS))
    rings = shapely.get_coordinates(shapely.get_exterior_ring(
        shapely.buffer(centres, radius, quad_segs=QUAD_SEGS)))
    corners = np.unique(np.round(rings, 9), axis=0)  # each octagon's corners, sorted
    inside = tree.query(shapely.points(corners), predicate="intersects")[0]
    corners = np.delete(corners, np.unique(inside), axis=0)  # corners on the union's rim
    nodes = np.vstack([a, b, corners])

    def blocked(i: int, js: np.ndarray) -> np.ndarray:
        segs = shapely.linestrings(np.stack([np.repeat(nodes[i:i + 1], len(js), 0),
                                             nodes[js]], axis=1))
        out = np.zeros(len(js), dtype=bool)
        out[np.unique(tree.query(segs, predicate="intersects")[0])] = True
        return out

    limit = DETOUR_FACTOR * float(np.hypot(*(b - a)))
    path = _search(nodes, blocked, limit)
    if path is None:
        return straight
    return [(float(nodes[k][0]), float(nodes[k][1])) for k in path]


#: a route keeps this much water beyond the hamper corridor's half-width off a known rock
ROUTE_MARGIN_M = 0.4


def route_clearance(ctx) -> float:
    """How far a planned leg keeps off a known rock point (m): the transit's hamper
    corridor (``ctx.half_width``: half a hull width + its margin, :mod:`.motion`) plus
    :data:`ROUTE_MARGIN_M`, so a vehicle on its route does not see the rock in its
    corridor."""
    return ctx.half_width + ROUTE_MARGIN_M


#: a transit stopped on its route goes round and re-plans at most this many times
#: (``strategy.routes = "replan"``), then hands over to the detour as with "once"
REPLAN_MAX = 3
#: s: a route stopped by a member on its leg waits this long (x 1 .. 1.75 by id), as a
#: straight leg does (motion.GIVE_WAY_S; motion imports this module)
YIELD_S = 3.0


def along(ctx):
    """Transit over the route's waypoints before the slot (a generator procedure, as
    :func:`.motion.transit`): ``(waypoints reached, None)``, or ``(k, MoveResult)`` of
    the move that was stopped.  With ``strategy.routes = "replan"`` a stopped move is
    followed by :func:`replan` (round what was seen, the route planned again from there)
    up to :data:`REPLAN_MAX` times; ``k`` > 0 whenever the vehicle left its planned start."""
    pol = policy.of(ctx.sc)
    if not pol.around_rocks or not ctx.plan.reef:
        return 0, None
    start = np.asarray(ctx.plan.positions[ctx.me], dtype=float)
    way = route(start, ctx.slot, ctx.plan.reef, route_clearance(ctx))
    if len(way) > 1:
        ctx.log.append(f"route around known rocks: {len(way) - 1} waypoints")
    reached, k, replans = 0, 0, 0
    while k < len(way) - 1:
        vec = np.asarray(way[k]) - ctx.position()
        d = float(np.hypot(*vec))
        stops = ctx.member_stops
        res = (yield Move(d, heading_of(vec), ctx.watch(heading_of(vec), d))) \
            if d >= 1e-6 else None
        if res is None or (isinstance(res, MoveResult) and res.state == "done"
                           and not res.hampered):
            k, reached = k + 1, reached + 1
            continue
        if not pol.replan_routes or replans >= REPLAN_MAX:
            return reached, res
        replans += 1
        way = yield from replan(ctx, np.asarray(way[k]), replans, ctx.member_stops > stops)
        if way is None:
            return reached, res
        k, reached = 0, reached + 1
    return reached, None


def replan(ctx, waypoint: np.ndarray, n: int, member: bool):
    """After a move of the route was stopped: give way to a member's hull (``member``: a
    member on its own leg, :func:`.motion.moving_members`; wait), or go
    round what the camera saw towards ``waypoint`` (:func:`.detour.escape`), then plan the
    route again from the dead-reckoned position (a generator procedure); the new
    waypoints, or None when the escape failed (the caller hands over to the detour)."""
    if member:
        yield Wait(YIELD_S * (1.0 + 0.25 * (ctx.me % 4)))
    else:
        ok = yield from escape(ctx, ctx.last_obstacles, waypoint - ctx.position(), count=False)
        if not ok:
            return None
    way = route(ctx.position(), ctx.slot, ctx.plan.reef, route_clearance(ctx))
    ctx.log.append(f"route re-planned ({n}): {len(way) - 1} waypoints")
    return way
