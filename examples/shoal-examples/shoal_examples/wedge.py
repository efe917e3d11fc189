"""A wedge (V) formation: ``pattern.kind = "wedge"`` or ``"shoal_examples.wedge:Wedge"``.

The leader (ord 0) sits at the apex, the origin of the pattern frame (+y toward the front).
The others alternate between the left arm (odd ords) and the right arm (even ords); the
``i``-th vehicle of an arm sits ``i d_e`` behind the apex along a line ``phi_e`` off the
backward axis:

    x = -/+ i d_e sin(phi_e),   y = -i d_e cos(phi_e)

and follows the one ahead of it on its arm (the first of each arm follows the leader).
``pattern.d_e`` and ``pattern.phi_e_deg`` are the spacing and the half-angle.  The wedge
has no ``formation_errors`` of its own, so a run reports shoal's generic error: each
vehicle's distance to its slot after a rigid fit of the wedge onto the final positions.
"""

from __future__ import annotations

import math

import numpy as np

from shoal.pattern import Slots


class Wedge:
    """A ``shoal.pattern.Pattern``: ``slots(n)`` (module doc)."""

    def __init__(self, sc):
        self.d_e = float(sc.pattern.d_e)
        self.phi = math.radians(float(sc.pattern.phi_e_deg))

    def slots(self, n: int) -> Slots:
        if n < 1:
            raise ValueError(f"a pattern needs at least one slot, got n={n}")
        k = np.arange(n)
        rank = (k + 1) // 2  # place along the arm, 0 = the apex
        side = np.where(k % 2 == 1, -1.0, 1.0)  # odd ords on the left (-x)
        xy = np.column_stack([side * rank * self.d_e * math.sin(self.phi),
                              -rank * self.d_e * math.cos(self.phi)])
        parent = [None] + [max(0, int(o) - 2) for o in k[1:]]
        return Slots(xy=xy, parent=tuple(parent))
