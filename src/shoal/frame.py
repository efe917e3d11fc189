"""The common frame ``o_c x_c y_c`` from the shared neighbour tables (docs/design.md §2).

Every vehicle measures, in its own compass-aligned frame, the relative position
``z_ij ~ p_j - p_i`` of each neighbour it sees.  With compasses the local frames differ
only by a translation, so the paper's chained transforms (Wang et al. 2019, cited for the
common frame) reduce to the linear least-squares problem

    minimise  sum over measured edges (i, j) of  w_ij |p_j - p_i - z_ij|^2

with one vehicle pinned at the origin.  Where there is no noise this equals chaining the
transforms along any spanning tree; where there is noise it averages every redundant
edge instead of trusting one path.  docs/frame.md records the readings.

* The two coordinates decouple: one sparse system ``B^T W B p = B^T W z`` with two
  right-hand sides (``B`` the edge-node incidence matrix without the anchor column),
  factorised once per solve (``shoal.graphs.solve_spd``: dense LU up to 400 vehicles, which
  spares a vehicle process the import of scipy, ``scipy.sparse.linalg.splu`` beyond).
* ``robust=True`` runs iteratively re-weighted least squares with a Huber weight on the
  residual *norm* of each edge (an edge is one measurement: a misread id corrupts both
  coordinates at once), floored at ``W_MIN`` so the factor never turns singular.  The
  Huber threshold is ``huber_k`` times a robust scale of the
  current edge residuals (their median, i.e. in metres, tied to the data) unless
  ``f_scale`` fixes it.
* Edges are directed (camera sightings) but one edge fixes a relative position, so the
  connectivity check (Assumption 1) uses the undirected graph.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from shoal.graphs import components, weighted_lsq
from shoal.ids import VehicleId

Table = Mapping[VehicleId, Sequence[tuple[VehicleId, float, float]]]

#: Huber threshold in units of the robust residual scale (median edge residual)
HUBER_K = 2.0
_IRLS_MAX = 200
_IRLS_TOL = 1e-9
#: smallest IRLS weight: a redescending (Cauchy) weight of a gross edge underflows towards 0,
#: and when such edges are all that join two parts of the graph the normal matrix becomes
#: numerically singular (splu: "Factor is exactly singular"); 1e-8 keeps every edge of the
#: connected graph in the factor while its pull stays negligible
W_MIN = 1e-8


class DisconnectedError(ValueError):
    """The perception graph does not connect the vehicles (Assumption 1 violated).

    ``components`` holds the connected components, each sorted, sorted by first id.
    """

    def __init__(self, components: Sequence[Sequence[VehicleId]]):
        self.components = tuple(tuple(c) for c in components)
        text = " | ".join("[" + ", ".join(str(v) for v in c) + "]" for c in self.components)
        super().__init__(f"perception graph is not connected (Assumption 1): components {text}")


@dataclass(frozen=True)
class FrameSolution:
    """Least-squares positions in the common frame, anchored at ``anchor`` = (0, 0).

    ``residuals`` maps each measured edge ``(i, j)`` to ``|p_j - p_i - z_ij|`` (the largest
    one if ``i`` reported ``j`` more than once); ``rms`` is over all measurements;
    ``downweighted`` lists the edges the robust solve trusted less than fully (residual
    above the Huber threshold at the end), empty for the plain solve; ``excluded`` the
    ids seen only in components that hold no member (see :func:`solve`).
    """

    positions: Mapping[VehicleId, tuple[float, float]]
    residuals: Mapping[tuple[VehicleId, VehicleId], float]
    anchor: VehicleId
    rms: float
    downweighted: tuple[tuple[VehicleId, VehicleId], ...] = ()
    excluded: tuple[VehicleId, ...] = ()
    weights: Mapping[tuple[VehicleId, VehicleId], float] = field(default_factory=dict)


def _edges(tables: Table) -> tuple[list[int], list[int], np.ndarray]:
    """Flatten the tables into (src, dst, z (m, 2)); bad entries raise a clear ValueError."""
    src: list[int] = []
    dst: list[int] = []
    zs: list[tuple[float, float]] = []
    for i, rows in tables.items():
        for row in rows:
            try:
                j, x, y = row
            except (TypeError, ValueError):
                raise ValueError(f"table of {i}: entry {row!r} is not (id, x, y)") from None
            if int(j) == int(i):
                raise ValueError(f"table of {i}: a vehicle cannot see itself")
            if not (math.isfinite(float(x)) and math.isfinite(float(y))):
                raise ValueError(f"table of {i}: non-finite position for {j}: ({x}, {y})")
            src.append(int(i))
            dst.append(int(j))
            zs.append((float(x), float(y)))
    return src, dst, np.asarray(zs, dtype=float).reshape(-1, 2)


def _components(nodes: list[int], src: np.ndarray, dst: np.ndarray) -> list[list[int]]:
    count, labels = components(len(nodes), src, dst)
    comps = [sorted(nodes[k] for k in np.flatnonzero(labels == c)) for c in range(count)]
    return sorted(comps)


def _lsq(n: int, anchor: int, src: np.ndarray, dst: np.ndarray, z: np.ndarray,
         w: np.ndarray) -> np.ndarray:
    """Weighted least squares of p_dst - p_src = z with p_anchor = 0; returns (n, 2)."""
    return weighted_lsq(n, anchor, np.asarray(src), np.asarray(dst), np.asarray(z, float),
                        np.asarray(w, dtype=float))


def _threshold(r: np.ndarray, f_scale: float | None, floor: float) -> float:
    return max(f_scale if f_scale is not None else HUBER_K * float(np.median(r)), floor)


def _huber(r: np.ndarray, thr: float) -> np.ndarray:
    """Huber weight of an edge residual norm: 1 inside the threshold, thr / r beyond."""
    return np.maximum(thr / np.maximum(r, thr), W_MIN)


def _cauchy(r: np.ndarray, thr: float) -> np.ndarray:
    """Cauchy (redescending) weight ``1 / (1 + (r / thr)^2)``: a gross edge stops pulling."""
    return np.maximum(1.0 / (1.0 + (r / thr) ** 2), W_MIN)


def _irls(n: int, anchor: int, src: np.ndarray, dst: np.ndarray, z: np.ndarray,
          p: np.ndarray, f_scale: float | None) -> tuple[np.ndarray, np.ndarray, float]:
    """Huber IRLS to convergence (convex: a unique optimum), then a few Cauchy rounds from
    there: a Huber edge keeps a pull of size ``thr`` however wrong it is, which a node seen
    by only two or three others cannot outvote; the redescending rounds remove it."""
    floor = 1e-9 * max(1.0, float(np.median(np.hypot(z[:, 0], z[:, 1]))))
    w, thr = np.ones(len(src)), math.inf
    for weight in (_huber, _cauchy):
        for _ in range(_IRLS_MAX):
            r = np.hypot(*(p[dst] - p[src] - z).T)
            thr = _threshold(r, f_scale, floor)
            w = weight(r, thr)
            p_new = _lsq(n, anchor, src, dst, z, w)
            step = float(np.max(np.abs(p_new - p)))
            p = p_new
            if step < _IRLS_TOL * max(1.0, float(np.max(np.abs(p)))):
                break
    return p, w, thr


def solve(tables: Table, robust: bool = False, members: Iterable[VehicleId] | None = None,
          *, f_scale: float | None = None) -> FrameSolution:
    """Positions of every vehicle in the common frame (docs/design.md §2, Wang et al. 2019 reading).

    ``tables[i]`` lists ``(j, x_ij, y_ij)``: ``p_j - p_i`` as ``i`` measured it.  An id that
    only appears in others' tables still gets a position.  Without ``members`` every id
    must be connected; with ``members`` those must be (an id mentioned nowhere is a
    component of its own), the anchor is the lowest member, and ids outside the members'
    component are left out (listed in ``excluded``).  ``robust`` uses Huber IRLS; ``f_scale``
    (metres) fixes its threshold instead of tying it to the residuals.

    Raises :class:`DisconnectedError` naming the components, ``ValueError`` on bad entries.
    """
    src_ids, dst_ids, z = _edges(tables)
    mem = None if members is None else sorted({int(v) for v in members})
    if mem is not None and not mem:
        raise ValueError("members is empty")
    nodes = sorted(set(int(v) for v in tables) | set(src_ids) | set(dst_ids) | set(mem or []))
    if not nodes:
        raise ValueError("no vehicles: the tables are empty")
    index = {v: k for k, v in enumerate(nodes)}
    src = np.array([index[v] for v in src_ids], dtype=int)
    dst = np.array([index[v] for v in dst_ids], dtype=int)
    comps = _components(nodes, src, dst)
    wanted = mem if mem is not None else nodes
    hit = [c for c in comps if set(c) & set(wanted)]
    if len(hit) > 1:
        raise DisconnectedError([[VehicleId(v) for v in c] for c in hit])
    keep = set(hit[0])
    excluded = tuple(VehicleId(v) for v in nodes if v not in keep)
    if excluded:
        inside = np.array([v in keep for v in src_ids], dtype=bool)
        nodes = hit[0]
        index = {v: k for k, v in enumerate(nodes)}
        src = np.array([index[v] for v, ok in zip(src_ids, inside, strict=True) if ok], dtype=int)
        dst = np.array([index[v] for v, ok in zip(dst_ids, inside, strict=True) if ok], dtype=int)
        z = z[inside]
    anchor = wanted[0]
    n = len(nodes)
    w = np.ones(len(src))
    p = _lsq(n, index[anchor], src, dst, z, w)
    thr = math.inf
    if robust and len(src):
        p, w, thr = _irls(n, index[anchor], src, dst, z, p, f_scale)
    sol = _pack(nodes, p, src, dst, z, w, anchor, thr if robust else math.inf)
    return replace(sol, excluded=excluded) if excluded else sol


def _pack(nodes: list[int], p: np.ndarray, src: np.ndarray, dst: np.ndarray, z: np.ndarray,
          w: np.ndarray, anchor: int, thr: float) -> FrameSolution:
    r = np.hypot(*(p[dst] - p[src] - z).T) if len(src) else np.zeros(0)
    residuals: dict[tuple[VehicleId, VehicleId], float] = {}
    weights: dict[tuple[VehicleId, VehicleId], float] = {}
    for a, b, rr, ww in zip(src, dst, r, w, strict=True):
        key = (VehicleId(nodes[a]), VehicleId(nodes[b]))
        if rr >= residuals.get(key, -1.0):
            residuals[key], weights[key] = float(rr), float(ww)
    down = tuple(sorted({k for k, rr in residuals.items() if rr > thr}))
    return FrameSolution(
        positions={VehicleId(v): (float(p[k, 0]), float(p[k, 1])) for k, v in enumerate(nodes)},
        residuals=residuals,
        anchor=VehicleId(anchor),
        rms=float(np.sqrt(np.mean(r**2))) if len(r) else 0.0,
        downweighted=down,
        weights=weights,
    )
