"""Generated scenario families: rock fields and spawn layouts from a seed and a density knob.

A scenario may carry a ``[generate]`` section with two optional generators::

    [generate.obstacles]            # a rock field, added to the explicit [[obstacles]]
    kind = "reef"                   # reef | grid | corridor | centroid
    density = 0.08                  # fraction of the area covered by rock
    area = [[-12, -12], [12, 12]]   # default: swarm.spawn.area
    radius = [0.3, 0.8]             # rock radii (reef: uniform in the range; grid,
                                    # centroid: the upper bound)
    gap = 1.2                       # reef: least free water between two rocks (m)
    width = 14.0                    # corridor: free width between the two walls (m)
    seed = 3                        # default: the scenario's seed

    [generate.spawn]                # how the starts are laid out in swarm.spawn.area
    layout = "clusters"             # uniform | line | clusters
    groups = 2                      # clusters: how many
    bridge = 3                      # clusters: vehicles in the chain between two groups
    seed = 3                        # default: the scenario's seed

Families (issue #14): ``reef`` - circles drawn uniformly over the whole area until
``density`` of it is rock (rocks among the starts and under the pattern); ``grid`` - a
regular grid of equal rocks whose spacing gives ``density``, at a random phase; ``corridor``
- two straight walls along x, ``width`` apart, with a reef of ``density`` between them;
``centroid`` - one rock in the middle of the area, where eq. 5 centres the pattern.  Spawn
layouts: ``uniform`` (as ``swarm.spawn`` draws today, the same stream), ``line`` (evenly
along the area's long axis, jittered across it), ``clusters`` (``groups`` groups at the
ends of the long axis joined by chains of ``bridge`` vehicles: a thin camera graph).

:func:`expand` runs where a scenario file is read (:func:`shoal.scenario_io.from_raw`,
used by the launcher's and the processes' readers) before :func:`shoal.scenario.from_dict`: the generated rocks are appended
to ``obstacles`` and the starts become ``swarm.positions``, so the validated scenario (and
its ``scenario.json``) holds plain obstacles and poses, the same for every process, and the
section itself is gone.  A field that cannot be placed, or that leaves no room for the
swarm or no connected camera graph (Assumption 1), raises
:class:`shoal.scenario.ScenarioError` naming the generator key and what failed (exit 2).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import msgspec
import numpy as np

from . import obstacles as obs
from . import scenario as sc
from .rng import stream

Density = Annotated[float, msgspec.Meta(ge=0.0, le=0.6)]
#: rock draws per rock placed before a reef gives up
_TRIES_PER_ROCK = 400
#: jitter across a line start (m)
LINE_JITTER_M = 0.5


class ObstacleField(sc._S):
    kind: Literal["reef", "grid", "corridor", "centroid"]
    density: Density = 0.05
    area: tuple[sc.XY, sc.XY] | None = None
    radius: tuple[sc.Pos, sc.Pos] = (0.3, 0.8)
    gap: sc.NonNeg = 1.2
    width: sc.Pos = 14.0
    seed: Annotated[int, msgspec.Meta(ge=0, le=2**63 - 1)] | None = None

    def __post_init__(self):
        if self.radius[1] < self.radius[0]:
            raise ValueError("radius must be [min, max] with max >= min")


class SpawnLayout(sc._S):
    layout: Literal["uniform", "line", "clusters"] = "uniform"
    groups: Annotated[int, msgspec.Meta(ge=2, le=64)] = 2
    bridge: Annotated[int, msgspec.Meta(ge=0, le=1000)] = 3
    seed: Annotated[int, msgspec.Meta(ge=0, le=2**63 - 1)] | None = None


class Generate(sc._S):
    obstacles: ObstacleField | None = None
    spawn: SpawnLayout | None = None


# ------------------------------------------------------------------ rock fields
def _circle(x: float, y: float, r: float) -> sc.Obstacle:
    return sc.Obstacle(circle=sc.Circle(center=(float(x), float(y)), radius=float(r)))


def _reef(rng, lo, hi, density: float, rmin: float, rmax: float, gap: float,
          key: str) -> list[sc.Obstacle]:
    """Non-overlapping circles, ``gap`` of water between any two, until ``density`` of the
    box is rock."""
    target = density * float(np.prod(hi - lo))
    got, rocks = 0.0, []
    c = np.zeros((0, 2))
    rr = np.zeros(0)
    tries = 0
    while got < target:
        budget = _TRIES_PER_ROCK * (len(rocks) + 1)
        if tries > budget:
            raise sc.ScenarioError(key, f"only {got / np.prod(hi - lo):.1%} of the area could "
                                   f"be rock with {gap:g} m between rocks; lower it")
        tries += 1
        r = rng.uniform(rmin, rmax)
        p = rng.uniform(lo, hi)
        if len(c) and np.min(np.hypot(*(c - p).T) - rr - r) < gap:
            continue
        c, rr = np.vstack([c, p]), np.append(rr, r)
        rocks.append(_circle(p[0], p[1], r))
        got += math.pi * r * r
    return rocks


def _grid(rng, lo, hi, density: float, r: float, hull: float, key: str) -> list[sc.Obstacle]:
    if density == 0:
        return []
    step = r * math.sqrt(math.pi / density)
    if step - 2 * r < 2 * hull + 0.2:
        raise sc.ScenarioError(key, f"a grid of {density:g} leaves {step - 2 * r:.2f} m between "
                               f"rocks of radius {r:g} m: no room for a hull "
                               f"({2 * hull:.2f} m); lower it")
    phase = rng.uniform(0.0, step, size=2)
    xs = np.arange(lo[0] + phase[0], hi[0], step)
    ys = np.arange(lo[1] + phase[1], hi[1], step)
    return [_circle(x, y, r) for x in xs for y in ys]


def _corridor(rng, lo, hi, f: ObstacleField, key: str) -> list[sc.Obstacle]:
    cy = float(0.5 * (lo[1] + hi[1]))
    x0, x1, t = float(lo[0]) - 2.0, float(hi[0]) + 2.0, 1.0
    walls = []
    for sgn in (-1.0, 1.0):
        y_in = cy + sgn * f.width / 2
        y_out = y_in + sgn * t
        a, b = sorted((float(y_in), float(y_out)))
        walls.append(sc.Obstacle(polygon=((x0, a), (x1, a), (x1, b), (x0, b))))
    inner_lo = np.array([lo[0], cy - f.width / 2 + f.radius[1] + f.gap])
    inner_hi = np.array([hi[0], cy + f.width / 2 - f.radius[1] - f.gap])
    if f.density == 0 or np.any(inner_hi <= inner_lo):
        return walls
    return walls + _reef(rng, inner_lo, inner_hi, f.density, *f.radius, f.gap, key)


def field_obstacles(f: ObstacleField, s: sc.Scenario) -> list[sc.Obstacle]:
    """The rocks of field ``f`` for scenario ``s`` (deterministic in the field's seed)."""
    from . import spawn  # (scipy) only where a scenario is generated

    key = "generate.obstacles.density"
    area = f.area or s.swarm.spawn.area
    lo, hi = np.array(area[0], dtype=float), np.array(area[1], dtype=float)
    if np.any(hi <= lo):
        raise sc.ScenarioError("generate.obstacles.area", "must be [[xmin, ymin], [xmax, ymax]]")
    rng = stream(s.seed if f.seed is None else f.seed, "obstacles")
    if f.kind == "reef":
        return _reef(rng, lo, hi, f.density, *f.radius, f.gap, key)
    if f.kind == "grid":
        return _grid(rng, lo, hi, f.density, f.radius[1], spawn.hull_radius(s), key)
    if f.kind == "corridor":
        return _corridor(rng, lo, hi, f, key)
    mid = 0.5 * (lo + hi)
    return [_circle(mid[0], mid[1], f.radius[1])]


# ------------------------------------------------------------------ spawn layouts
def _regions(lay: SpawnLayout, s: sc.Scenario) -> list[tuple[np.ndarray, float]]:
    """(centre, radius) of the disk each vehicle is drawn in, vehicle 1 first."""
    from . import spawn  # (scipy) only where a scenario is generated

    (x0, y0), (x1, y1) = s.swarm.spawn.area
    n = s.swarm.count
    lo, hi = np.array([x0, y0]), np.array([x1, y1])
    axis = int(hi[1] - lo[1] > hi[0] - lo[0])  # the long axis
    mid = 0.5 * (lo + hi)
    length = float(hi[axis] - lo[axis])

    def at(u: float) -> np.ndarray:
        p = mid.copy()
        p[axis] = lo[axis] + u
        return p

    if lay.layout == "line":
        return [(at((k + 0.5) * length / n), LINE_JITTER_M) for k in range(n)]
    chain = lay.bridge * (lay.groups - 1)
    members = n - chain
    if members < lay.groups:
        raise sc.ScenarioError("generate.spawn.bridge", f"{n} vehicles cannot make {lay.groups}"
                               f" groups and {chain} bridge vehicles")
    sep = max(s.swarm.spawn.min_separation, 2 * spawn.hull_radius(s))
    per = [members // lay.groups + (g < members % lay.groups) for g in range(lay.groups)]
    big = sep * math.sqrt(max(per)) * 0.9 + sep
    if 2 * big * lay.groups > length:
        raise sc.ScenarioError("generate.spawn.groups", f"{lay.groups} groups of up to "
                               f"{max(per)} need {2 * big * lay.groups:.1f} m along the "
                               f"spawn area, it has {length:.1f} m")
    centres = [big + g * (length - 2 * big) / (lay.groups - 1) for g in range(lay.groups)]
    out = [(at(c), big) for g, c in enumerate(centres) for _ in range(per[g])]
    for g in range(lay.groups - 1):
        a, b = centres[g] + big, centres[g + 1] - big
        out += [(at(a + (k + 1) * (b - a) / (lay.bridge + 1)), 0.3) for k in range(lay.bridge)]
    return out


def _draw(regions, s: sc.Scenario, rng: np.random.Generator) -> np.ndarray:
    from . import spawn  # (scipy) only where a scenario is generated

    r = spawn.hull_radius(s)
    sep = max(s.swarm.spawn.min_separation, 2 * r)
    placed = np.empty((0, 2))
    for k, (c, rad) in enumerate(regions, start=1):
        ang = rng.uniform(0, 2 * np.pi, s.swarm.spawn.max_tries)
        dist = rad * np.sqrt(rng.uniform(0, 1, s.swarm.spawn.max_tries))
        cand = c + np.column_stack([dist * np.cos(ang), dist * np.sin(ang)])
        ok = obs.signed_clearance(cand, s.obstacles) >= r
        if len(placed):
            ok &= np.linalg.norm(cand[:, None] - placed[None], axis=2).min(axis=1) >= sep
        good = np.flatnonzero(ok)
        if not len(good):
            raise spawn.SpawnError(f"could not place vehicle {k} of {len(regions)} near "
                                   f"({c[0]:g}, {c[1]:g}) (clear of rocks, {sep:g} m apart)")
        placed = np.vstack([placed, cand[good[0]]])
    return placed


def layout_poses(lay: SpawnLayout, s: sc.Scenario) -> tuple:
    """Initial poses for layout ``lay`` (redrawn while the camera graph is disconnected)."""
    from . import spawn  # (scipy) only where a scenario is generated

    rng = stream(s.seed if lay.seed is None else lay.seed, "spawn")
    if lay.layout == "uniform":
        if lay.seed is not None:
            s = msgspec.structs.replace(s, seed=lay.seed)
        return spawn.initial_poses(s)
    regions = _regions(lay, s)
    err = None
    for _ in range(spawn.MAX_RESAMPLES):
        try:
            xy = _draw(regions, s, rng)
        except spawn.SpawnError as e:
            err = e
            continue
        heads = rng.uniform(0.0, 360.0, size=len(xy))
        poses = tuple(spawn.Pose(id=k, x=float(x), y=float(y), heading_deg=float(h))
                      for k, ((x, y), h) in enumerate(zip(xy, heads, strict=True), start=1))
        try:
            spawn.check_assumption_1(poses, s)
            return poses
        except spawn.SpawnError as e:
            err = e
    raise spawn.SpawnError(f"{err} (after {spawn.MAX_RESAMPLES} draws)")


# ------------------------------------------------------------------ expansion
def _convert(raw: Any, tp, prefix: str):
    try:
        return msgspec.convert(raw, tp, strict=False)
    except msgspec.ValidationError as e:
        key, problem = sc._key_of(e)
        full = ".".join(x for x in (prefix, key) if x)
        raise sc.ScenarioError(full, problem) from None


def expand(data: dict[str, Any]) -> dict[str, Any]:
    """The raw table with its ``[generate]`` section turned into obstacles and positions
    (module doc); unchanged without one."""
    from . import spawn  # (scipy) only where a scenario is generated

    if "generate" not in data:
        return data
    gen = _convert(data["generate"], Generate, "generate")
    base = {k: v for k, v in data.items() if k != "generate"}
    s0 = _convert(base, sc.Scenario, "")
    if s0.swarm.spawn is None:
        raise sc.ScenarioError("generate", "needs swarm.spawn (the area the starts are "
                               "drawn in), not swarm.positions")
    rocks = field_obstacles(gen.obstacles, s0) if gen.obstacles else []
    s1 = msgspec.structs.replace(s0, obstacles=s0.obstacles + tuple(rocks))
    try:
        poses = layout_poses(gen.spawn or SpawnLayout(), s1)
    except spawn.SpawnError as e:
        key = ("generate.obstacles.density" if gen.obstacles and gen.obstacles.kind != "centroid"
               else "generate.spawn.layout")
        raise sc.ScenarioError(key, f"no room for the swarm or no connected camera graph: "
                               f"{e}") from None
    out = dict(base)
    out["obstacles"] = list(base.get("obstacles", [])) + [msgspec.to_builtins(o) for o in rocks]
    swarm = {k: v for k, v in base["swarm"].items() if k != "spawn"}
    swarm["positions"] = [[p.x, p.y, p.heading_deg] for p in poses]
    out["swarm"] = swarm
    return out
