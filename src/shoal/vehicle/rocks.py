"""Rock points in the neighbour tables, so the plan can keep slots off rocks (a deviation).

The paper's tables (Alg. 1 line 4) carry neighbour sightings only, so TOLC (eq. 5) places
the pattern on the members alone and a slot can land on or beside a rock: the vehicle is
hampered short of it and its ADWCC loops are pushed off by the obstacle term, which is the
whole tail of Fig. 7's errors (docs/results.md).  Rule (``strategy.rocks = "share"``):

* after its scan, a vehicle adds up to :data:`MAX_ENTRIES` of the obstacle points its
  camera saw to its table, as entries with the reserved id :data:`ROCK` (0, never a
  vehicle): one point per :data:`CELL_M` grid cell of its compass-aligned frame, the point
  nearest itself in each cell, the cells nearest itself first (its best-measured ones);
* the frame solve ignores them (:func:`split`); the plan moves each member's points into
  the common frame by the member's solved position (:func:`common_points`) and keeps every
  slot :func:`shoal.vehicle.planning.hull_clearance` away from them, as from a hull that
  holds no slot (:func:`shoal.clearing.clear_offset`, the smallest translation);
* unless that translation is longer than :func:`max_shift` (two pattern spacings ``d_e``):
  then the rocks lie *inside* the pattern, no small move clears them, and moving the whole
  formation off them costs more than they do (measured: paper-matlab-10 rescaled to 21
  vehicles, whose 8 point rocks sit on a 6.5 m ring inside the 6-layer pyramid, needed
  8.7-10.1 m and took t_cvg 102 -> 265 s); the plan then clears the dead hulls alone and the
  rocks are left to the loops' blocked-slot rule, as in the paper.

Every member plans from the same agreed tables, so every member gets the same points and
the same plan.  Without rocks in sight nothing changes: no entry, the paper's plan.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from shoal.graphs import nearest_dist

#: the table id of a rock point (vehicle ids start at 1)
ROCK = 0
#: grid of the points a vehicle shares (m): about a hull length
CELL_M = 0.5
#: rock points closer than this in a coordinate count as equal when ordered (m)
SNAP_M = 1e-6
#: rock points per table at most (one fragment of a 64-byte packet)
MAX_ENTRIES = 8


#: the longest move off rocks, in pattern spacings d_e (module doc)
MAX_SHIFT_DE = 2.0


def max_shift(d_e: float) -> float:
    """The longest translation of the pattern the plan makes to clear rocks (m)."""
    return MAX_SHIFT_DE * float(d_e)


def entries(obstacles, cell: float = CELL_M, limit: int = MAX_ENTRIES
            ) -> list[tuple[int, float, float]]:
    """Table entries ``(ROCK, x, y)`` for the obstacle points ``(M, 2)`` a scan saw, relative
    to the vehicle (module doc).  Deterministic and independent of the points' order."""
    p = np.asarray(obstacles, dtype=float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if not len(p) or limit < 1:
        return []
    d = np.hypot(p[:, 0], p[:, 1])
    # the nearest point of each cell, nearest cells first; exact ties by x, y
    keep = _first_per_cell(p, np.lexsort((p[:, 1], p[:, 0], d)), cell)[:limit]
    return [(ROCK, float(x), float(y)) for x, y in keep]


def _first_per_cell(p: np.ndarray, order: np.ndarray, cell: float) -> np.ndarray:
    """The first point of each ``cell`` grid cell in ``order``, in that order."""
    _, first = np.unique(np.floor(p[order] / cell).astype(np.int64), axis=0,
                         return_index=True)
    return p[order[np.sort(first)]]


def split(table: Sequence[tuple[int, float, float]]
          ) -> tuple[list[tuple[int, float, float]], list[tuple[float, float]]]:
    """(neighbour sightings, rock points) of one table."""
    seen = [(int(j), float(x), float(y)) for j, x, y in table if int(j) != ROCK]
    rocks = [(float(x), float(y)) for j, x, y in table if int(j) == ROCK]
    return seen, rocks


def relevant(points, slots, clearance: float, shift: float, cell: float = CELL_M
             ) -> np.ndarray:
    """The rock points that can matter to a move of at most ``shift``: one per ``cell``
    grid cell (several members see one rock; the lowest ``(x, y)`` of the cell, so the set
    does not depend on the members' order), and only those within ``clearance + shift`` of
    some slot.  The cell is the resolution the rocks are shared at anyway; the distance
    rule is exact: if the least move off these is at most ``shift``, every point left out
    is still farther than ``clearance`` from every moved slot; if it is longer, the least
    move off all of them is longer too.  Keeps the clearing problem small (a vehicle
    process then needs no scipy, shoal.graphs)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    s = np.asarray(slots, dtype=float).reshape(-1, 2)
    if not len(p) or not len(s):
        return np.zeros((0, 2))
    p = reduce(p, cell)
    return p[nearest_dist(s, p) <= clearance + shift]


def reduce(points, cell: float = CELL_M) -> np.ndarray:
    """One point per ``cell`` grid cell: the lowest ``(x, y)`` of the cell (on a
    :data:`SNAP_M` grid, so a tie stays one under frame-solve noise), in that order."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if not len(p):
        return np.zeros((0, 2))
    g = np.round(p / SNAP_M)
    return _first_per_cell(p, np.lexsort((g[:, 1], g[:, 0])), cell)


def common_points(rocks: Mapping[int, Sequence[tuple[float, float]]],
                  positions: Mapping[int, Sequence[float]]) -> np.ndarray:
    """Every member's rock points in the common frame ``(M, 2)``: its solved position plus
    the point (tables are compass-aligned), members in id order; points of a vehicle the
    frame did not place are left out."""
    out = [np.asarray(positions[v], dtype=float) + np.asarray(pts, dtype=float).reshape(-1, 2)
           for v, pts in sorted(rocks.items()) if pts and v in positions]
    return np.vstack(out) if out else np.zeros((0, 2))
