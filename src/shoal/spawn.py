"""Initial poses of the swarm and the check of the paper's Assumption 1 (pure).

Assumption 1 of the paper: the initial perception digraph is connected, i.e. every vehicle
can be reached from every other through a chain of vehicles that can see each other.  Here
the *camera graph* has an edge between two vehicles when they are within
``camera.range_m`` of each other and the straight line of sight between their centres is
clear of obstacles (a scan turns through 360 deg, so the field of view does not matter).
Hulls are not treated as occluders here: a scan from a slightly different pose sees past a
hull, but not past a rock.

Poses come from ``swarm.positions`` or are drawn from ``swarm.spawn`` with the stream
``shoal.rng.stream(seed, "spawn")``: uniform in the area, at least ``min_separation``
(and never less than two hull radii) between hull centres, one hull radius clear of every
obstacle and of the arena walls, headings uniform in [0, 360).  A draw whose camera graph
is disconnected is thrown away and redrawn (up to :data:`MAX_RESAMPLES` times); then
:class:`SpawnError` names the components.  Explicit positions that overlap, sit in a rock
or violate Assumption 1 raise at once (the launcher reports it and exits 2).
"""

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import obstacles as obs
from .ids import vehicle_ids
from .rng import stream
from .scenario import Scenario
from .wire import Pose

#: whole-swarm redraws when a random spawn breaks Assumption 1
MAX_RESAMPLES = 50
#: candidate points drawn per batch when placing one vehicle
_BATCH = 64


class SpawnError(ValueError):
    """The initial poses are impossible or violate Assumption 1."""


def hull_radius(s: Scenario) -> float:
    """Radius of the circle around a hull (half its diagonal)."""
    return 0.5 * math.hypot(s.vehicle.length_m, s.vehicle.width_m)


def _xy(poses) -> np.ndarray:
    return np.array([(p.x, p.y) for p in poses], dtype=float).reshape(-1, 2)


def camera_graph(poses, s: Scenario) -> list[tuple[int, int]]:
    """Edges (id_a, id_b), id_a < id_b, of vehicles that can see each other (see module doc)."""
    xy = _xy(poses)
    ids = np.array([p.id for p in poses])
    i, j = np.triu_indices(len(xy), k=1)
    near = np.linalg.norm(xy[i] - xy[j], axis=1) <= s.camera.range_m
    i, j = i[near], j[near]
    clear = ~obs.segments_blocked(xy[i], xy[j], s.obstacles)
    a, b = ids[i[clear]], ids[j[clear]]
    return sorted((int(min(x, y)), int(max(x, y))) for x, y in zip(a, b, strict=True))


def components(ids, edges) -> list[tuple[int, ...]]:
    """Connected components of the undirected graph (ids, edges), each sorted, by lowest id."""
    ids = sorted(int(v) for v in ids)
    index = {v: k for k, v in enumerate(ids)}
    rows = [index[a] for a, _ in edges]
    cols = [index[b] for _, b in edges]
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(ids), len(ids)))
    _, label = connected_components(graph, directed=False)
    groups: dict[int, list[int]] = {}
    for v, lab in zip(ids, label, strict=True):
        groups.setdefault(int(lab), []).append(v)
    return sorted((tuple(g) for g in groups.values()), key=lambda g: g[0])


def check_assumption_1(poses, s: Scenario) -> None:
    """Raise :class:`SpawnError` naming the components if the camera graph is disconnected."""
    comps = components([p.id for p in poses], camera_graph(poses, s))
    if len(comps) > 1:
        names = "; ".join("{" + ", ".join(str(v) for v in c) + "}" for c in comps)
        raise SpawnError(
            f"Assumption 1 is violated: the camera graph (range {s.camera.range_m} m, lines of "
            f"sight clear of obstacles) is not connected; components: {names}")


def _check_placement(xy: np.ndarray, s: Scenario) -> None:
    r = hull_radius(s)
    (ax0, ay0), (ax1, ay1) = s.world.arena
    for k, (x, y) in enumerate(xy, start=1):
        if not (ax0 + r <= x <= ax1 - r and ay0 + r <= y <= ay1 - r):
            raise SpawnError(f"vehicle {k} at ({x:g}, {y:g}) is outside the arena {s.world.arena}")
    clear = obs.signed_clearance(xy, s.obstacles)
    for k in np.flatnonzero(clear < r):
        raise SpawnError(f"vehicle {k + 1} at ({xy[k, 0]:g}, {xy[k, 1]:g}) overlaps an obstacle")
    if len(xy) > 1:
        i, j = np.triu_indices(len(xy), k=1)
        d = np.linalg.norm(xy[i] - xy[j], axis=1)
        for m in np.flatnonzero(d < 2 * r):
            raise SpawnError(f"vehicles {i[m] + 1} and {j[m] + 1} overlap ({d[m]:.2f} m apart)")


def _draw(s: Scenario, rng: np.random.Generator) -> np.ndarray:
    sp = s.swarm.spawn
    r = hull_radius(s)
    (x0, y0), (x1, y1) = sp.area
    (ax0, ay0), (ax1, ay1) = s.world.arena
    lo = np.array([max(x0, ax0 + r), max(y0, ay0 + r)])
    hi = np.array([min(x1, ax1 - r), min(y1, ay1 - r)])
    if np.any(hi <= lo):
        raise SpawnError(f"spawn area {sp.area} does not fit inside the arena {s.world.arena}")
    sep = max(sp.min_separation, 2 * r)
    placed = np.empty((0, 2))
    for k in range(1, s.swarm.count + 1):
        tries, spot = 0, None
        while tries < sp.max_tries and spot is None:
            n = min(_BATCH, sp.max_tries - tries)
            cand = rng.uniform(lo, hi, size=(n, 2))
            ok = obs.signed_clearance(cand, s.obstacles) >= r
            if len(placed):
                gap = np.linalg.norm(cand[:, None, :] - placed[None], axis=2).min(axis=1)
                ok &= gap >= sep
            good = np.flatnonzero(ok)
            tries += n
            if len(good):
                spot = cand[good[0]]
        if spot is None:
            raise SpawnError(
                f"could not place vehicle {k} of {s.swarm.count} in {sp.area} after "
                f"{sp.max_tries} tries (min_separation {sep:g} m, clear of obstacles)")
        placed = np.vstack([placed, spot])
    return placed


def initial_poses(s: Scenario) -> tuple[Pose, ...]:
    """Poses of vehicles 1..N (world frame, heading degrees); raises :class:`SpawnError`."""
    ids = vehicle_ids(s.swarm.count)
    if s.swarm.positions is not None:
        xy = np.array([(x, y) for x, y, _ in s.swarm.positions], dtype=float)
        _check_placement(xy, s)
        poses = tuple(Pose(id=int(v), x=float(x), y=float(y), heading_deg=float(h % 360.0))
                      for v, (x, y, h) in zip(ids, s.swarm.positions, strict=True))
        check_assumption_1(poses, s)
        return poses
    rng = stream(s.seed, "spawn")
    err = None
    for _ in range(MAX_RESAMPLES):
        xy = _draw(s, rng)
        heads = rng.uniform(0.0, 360.0, size=len(xy))
        poses = tuple(Pose(id=int(v), x=float(x), y=float(y), heading_deg=float(h))
                      for v, (x, y), h in zip(ids, xy, heads, strict=True))
        try:
            check_assumption_1(poses, s)
            return poses
        except SpawnError as e:
            err = e
    raise SpawnError(f"{err} (after {MAX_RESAMPLES} random draws from swarm.spawn)")
