"""Formation patterns: where the slots are and who follows whom.

The pyramid of the paper (Fig. 1, after Wang et al. 2019), as docs/design.md §4 reads it: layer 1
is the leader at the apex, layer ``l`` holds ``l`` slots; a child sits ``d_e`` from its parent
at ``phi_e`` off the parent's backward axis.  Every child but the right end of its layer has
its parent at its right-front; the right end uses its left-front parent.  Layer ``l``
(1-based), position ``k`` (0-based) lies at

    x = (2k - (l - 1)) d_e sin(phi_e),   y = -(l - 1) d_e cos(phi_e)

in the *pattern frame*: apex at (0, 0), +y pointing from the formation toward the apex, +x
to the apex's right (y turned 90 deg clockwise).  A partial last layer of ``m < l`` slots
takes positions ``k0 .. k0 + m - 1`` with ``k0 = floor((l - m) / 2)``: as central as the
lattice allows, and every child still sits exactly at ``d_e, phi_e`` from its parent (none of
them is a right end, so all use the right-front parent, which always exists).

``ord`` numbers the slots from the apex, layer by layer, left to right; ``Slots.xy`` row ``o``
is slot ``ord = o``.  Patterns are an interface (:class:`Pattern`, docs/plugins.md) so
another shape can be added: anything with ``slots(n) -> Slots``, named in a scenario's
``pattern.kind`` (:mod:`shoal.plugins`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

KINDS = ("pyramid",)


@dataclass(frozen=True, eq=False)
class Slots:
    """Slot positions (pattern frame, row = ord) and each slot's parent ord (None: leader)."""

    xy: np.ndarray
    parent: tuple[int | None, ...]
    #: (layer, position) of each ord, 1-based layer, 0-based position
    cell: tuple[tuple[int, int], ...] = field(default=())

    def __post_init__(self):
        xy = np.array(self.xy, dtype=float).reshape(-1, 2)
        xy.setflags(write=False)
        object.__setattr__(self, "xy", xy)
        if len(self.parent) != len(xy):
            raise ValueError(f"{len(xy)} slots but {len(self.parent)} parents")

    def __len__(self) -> int:
        return len(self.xy)


@runtime_checkable
class Pattern(Protocol):
    """A formation shape (docs/plugins.md "Pattern").

    ``slots(n)`` for any ``n >= 1``: :class:`Slots` of ``n`` finite points (m) in the
    pattern frame (+y toward the front; the frame's origin and scale are the pattern's own:
    the plan moves the slots' centroid onto the vehicles' centroid, eq. 5), row = ord, and
    each slot's parent ord or None.  Deterministic, no clock, no global RNG.  Optional:
    ``formation_errors(final_xy, ord_of, axis_deg) -> (metrics, per_child)`` for
    ``summary.json``; without it a run reports the slot errors after a rigid fit
    (:func:`shoal.metrics.fitted_slot_errors`)."""

    def slots(self, n: int) -> Slots: ...


def layer_cells(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(layer, position) of every ord of an ``n``-slot pyramid, vectorised (docs/design.md §4)."""
    if n < 1:
        raise ValueError(f"a pattern needs at least one slot, got n={n}")
    ords = np.arange(n)
    # layer l (1-based) starts at ord l(l-1)/2; invert the triangular numbers
    layer = np.floor((1.0 + np.sqrt(1.0 + 8.0 * ords)) / 2.0).astype(np.int64)
    layer -= (layer * (layer - 1) // 2) > ords          # guard against sqrt rounding
    layer += ((layer + 1) * layer // 2) <= ords
    pos = ords - layer * (layer - 1) // 2
    last = layer[-1]
    m = n - last * (last - 1) // 2                        # slots in the last layer
    if m < last:                                          # partial last layer: centre it
        pos = pos + np.where(layer == last, (last - m) // 2, 0)
    return layer, pos


@dataclass(frozen=True)
class Pyramid:
    """The paper's pyramid (Fig. 1): spacing ``d_e`` (m), angle ``phi_e`` (radians)."""

    d_e: float
    phi_e: float

    def __post_init__(self):
        if not (math.isfinite(self.d_e) and self.d_e > 0):
            raise ValueError(f"d_e must be a positive finite distance, got {self.d_e!r}")
        if not (0.0 < self.phi_e < math.pi / 2):
            raise ValueError(f"phi_e must lie in (0, pi/2) radians, got {self.phi_e!r}")

    def slots(self, n: int) -> Slots:
        layer, pos = layer_cells(int(n))
        sx = self.d_e * math.sin(self.phi_e)
        cy = self.d_e * math.cos(self.phi_e)
        xy = np.column_stack([(2 * pos - (layer - 1)) * sx, -(layer - 1) * cy])
        # right-front parent (l-1, k), except the right end of a full layer: left-front
        # (l-1, k-1); layer l-1 is always full, so its ord is (l-1)(l-2)/2 + position
        k_parent = np.where(pos == layer - 1, pos - 1, pos)
        ord_parent = (layer - 1) * (layer - 2) // 2 + k_parent
        parent = [None, *ord_parent[1:].tolist()]
        cells = tuple(zip(layer.tolist(), pos.tolist(), strict=True))
        return Slots(xy=xy, parent=tuple(parent), cell=cells)


def make_pattern(kind: str, d_e: float, phi_e_deg: float) -> Pattern:
    """The pattern ``kind`` (only "pyramid") with spacing ``d_e`` and angle ``phi_e_deg``."""
    if kind != "pyramid":
        raise ValueError(f"unknown pattern kind {kind!r}; known: {', '.join(KINDS)}")
    if not (math.isfinite(phi_e_deg) and 0.0 < phi_e_deg < 90.0):
        raise ValueError(f"phi_e must lie in (0, 90) degrees, got {phi_e_deg!r}")
    return Pyramid(d_e=float(d_e), phi_e=math.radians(phi_e_deg))


def pyramid(sc) -> Pyramid:
    """The ``pattern.kind = "pyramid"`` factory (:mod:`shoal.plugins`): the scenario's
    ``pattern.d_e`` and ``pattern.phi_e_deg``."""
    return make_pattern("pyramid", sc.pattern.d_e, sc.pattern.phi_e_deg)
