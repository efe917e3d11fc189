"""A scenario grown (or shrunk) to N vehicles at constant density, for ``shoal sweep --count``.

Explicit ``swarm.positions`` cannot be stretched to another N, so the scaled scenario always
uses a random spawn (``shoal.spawn``, stream "spawn" of the run's seed) — also at the
scenario's own N, so that every point of a curve comes from the same distribution:

* the base area is the scenario's ``swarm.spawn.area``, or the bounding box of its explicit
  positions widened by ``min_separation`` on every side; its centre is kept and both sides
  grow with ``sqrt(N / N0)`` (constant vehicles per square metre; ``N0`` the base count);
* ``min_separation`` is kept (1.5 m when the base had positions);
* the arena grows, when needed, to hold the spawn area plus a margin of the pyramid's
  extent (``(L - 1) d_e`` for L layers) + 10 m on every side, so the formation fits;
* ``channel.max_packet_bytes`` grows, when needed, to the smallest multiple of 16 bytes
  that holds the vehicle protocol's heartbeat and epoch roster for N vehicles
  (``shoal.vehicle.acoustic.check_capacity``: 64 bytes carry at most ~70 vehicles);
* obstacles, noise and everything else are kept as they are.
"""

from __future__ import annotations

import math

from shoal import scenario as sc

MARGIN_M = 10.0


def layers(n: int) -> int:
    """Layers of an n-slot pyramid (layer l holds l slots)."""
    return math.ceil((math.sqrt(8 * n + 1) - 1) / 2)


def base_area(s: sc.Scenario) -> tuple[tuple[float, float], tuple[float, float], float]:
    """(centre, half sizes, min_separation) of the scenario's spawn region."""
    if s.swarm.spawn is not None:
        (x0, y0), (x1, y1) = s.swarm.spawn.area
        sep = s.swarm.spawn.min_separation
    else:
        sep = 1.5
        xs = [p[0] for p in s.swarm.positions]
        ys = [p[1] for p in s.swarm.positions]
        x0, x1, y0, y1 = min(xs) - sep, max(xs) + sep, min(ys) - sep, max(ys) + sep
    return ((x0 + x1) / 2, (y0 + y1) / 2), ((x1 - x0) / 2, (y1 - y0) / 2), sep


def packet_bytes(n: int, current: int) -> int:
    """``current`` if the vehicle protocol fits for n vehicles, else the next multiple of 16."""
    from shoal.vehicle import acoustic as ac

    need = max(ac.hb_size(n, 1), ac.epoch_size(n))
    return current if need <= current else int(16 * math.ceil(need / 16))


def scaled(s: sc.Scenario, n: int, density: float = 1.0) -> sc.Scenario:
    """The scenario with ``n`` vehicles (see the module docstring); ``density`` > 1 packs
    them that many times denser than the base (benches of very large N, where isolated
    vehicles at the base density break Assumption 1).  Raises ScenarioError."""
    if n < 1:
        raise sc.ScenarioError("swarm.count", f"--count must be >= 1, got {n}")
    if not density > 0:
        raise ValueError(f"density must be > 0, got {density}")
    (cx, cy), (hx, hy), sep = base_area(s)
    f = math.sqrt(n / s.swarm.count / density)
    hx, hy = hx * f, hy * f
    d = sc.to_dict(s)
    d["swarm"] = {"count": n, "spawn": {"area": [[cx - hx, cy - hy], [cx + hx, cy + hy]],
                                        "min_separation": sep}}
    reach = (layers(n) - 1) * s.pattern.d_e + MARGIN_M
    (ax0, ay0), (ax1, ay1) = s.world.arena
    d["world"]["arena"] = [[min(ax0, cx - hx - reach), min(ay0, cy - hy - reach)],
                           [max(ax1, cx + hx + reach), max(ay1, cy + hy + reach)]]
    d["channel"]["max_packet_bytes"] = packet_bytes(n, s.channel.max_packet_bytes)
    d["faults"] = [f for f in d["faults"] if _fault_fits(f, n)]
    return sc.from_dict(d)


def _fault_fits(f: dict, n: int) -> bool:
    """Faults naming vehicles beyond n are dropped (they cannot apply)."""
    named = ([f["vehicle"]] if f.get("vehicle") is not None else []) + \
        [v for g in (f.get("groups") or ()) for v in g]
    return all(v <= n for v in named)


def random_obstacles(s: sc.Scenario, k: int, radius: tuple[float, float] = (0.3, 0.4)
                     ) -> sc.Scenario:
    """The scenario with its obstacles replaced by ``k`` random circles (paper Fig. 7:
    "different initial distributions and obstacles"): centres uniform in the spawn region
    (:func:`base_area`), radii uniform in ``radius``, drawn from the stream
    ``shoal.rng.stream(seed, "obstacles")`` so every seed has its own rocks.  The spawn
    then keeps every hull clear of them (``shoal.spawn``)."""
    from shoal.rng import stream

    (cx, cy), (hx, hy), _ = base_area(s)
    rng = stream(s.seed, "obstacles")
    xy = rng.uniform([cx - hx, cy - hy], [cx + hx, cy + hy], size=(k, 2))
    r = rng.uniform(radius[0], radius[1], size=k)
    d = sc.to_dict(s)
    d["obstacles"] = [{"circle": {"center": [float(x), float(y)], "radius": float(q)}}
                      for (x, y), q in zip(xy, r, strict=True)]
    return sc.from_dict(d)
