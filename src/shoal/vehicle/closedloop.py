"""Closed-loop transit: ``strategy.transit = "closed"`` (#16, second round).

A dead-reckoned leg (the paper's Strategy 1 (1), ``transit = "dead-reckoned"``) ends off
its slot by the odometry's drift, and the settle loops (``settle = "adwcc"``) stop to take
frames to correct it.  While moving, the camera takes frames anyway (the hamper watch,
:func:`shoal.vehicle.motion.hamper_watch`), and near the slot it sees the members whose
slots are near: the same relative measurements an ADWCC loop uses (eq. 6's ``e_ij``).
For a member ``j`` heard arrived (:class:`shoal.vehicle.legclock.LegClock`: its own loops
put it at its slot among its neighbours, and it does not move any more), the sighting ``r_j`` against the
plan's expected vector from the dead-reckoned position ``p``,
``o_j = r_j - (slot_j - p)``, says how far the dead reckoning is off; each member's latest
``o_j`` is kept (the drift grows along the leg: the latest is the best), and when the leg
ends the vehicle makes one more short move by their median (robust to one misread or
moving member; sightings farther than ``OUTLIER_FLOOR`` x d_e from expected are left out,
as the loops' outlier rule does).  Corrections below ``FIX_MIN`` x eps_tr are not made (a
loop would stop there).  No stop, no scan of its own: what is saved is settle loops.

The first vehicles to arrive see nobody settled and stay dead-reckoned; the last ones -
which decide t_cvg - see the most.  Pure: frames and the heard state come in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator

import numpy as np

from shoal import wire
from shoal.scenario import eps_tr

from .motion import OUTLIER_FLOOR, MotionContext
from .primitives import Move, Request, heading_of

#: x eps_tr: a smaller end-of-leg correction is not made
FIX_MIN = 0.5


class LegFix:
    """The sightings of settled members during one leg (module doc)."""

    def __init__(self, ctx: MotionContext):
        self.ctx = ctx
        self.offsets: dict[int, tuple[float, float]] = {}  # member -> latest o_j

    def wrap(self, watch: Callable[[wire.CameraFrame, float], bool]
             ) -> Callable[[wire.CameraFrame, float], bool]:
        """A Move watch that looks at each frame first, then asks ``watch``."""
        def w(frame: wire.CameraFrame, travelled: float) -> bool:
            self.see(frame)
            return watch(frame, travelled)
        return w

    def see(self, frame: wire.CameraFrame) -> None:
        ctx = self.ctx
        if not frame.ok or not frame.neighbours or ctx.peers is None:
            return
        pos, done, slot = ctx.position(), ctx.peers.settled, ctx.plan.slot
        gate = OUTLIER_FLOOR * ctx.sc.pattern.d_e
        for d in frame.neighbours:
            if d.id == ctx.me or d.id not in done or d.id not in slot:
                continue
            sx, sy = slot[d.id]
            o = (d.x - (sx - pos[0]), d.y - (sy - pos[1]))
            if math.hypot(*o) <= gate:
                self.offsets[d.id] = o

    def correction(self) -> np.ndarray | None:
        """The median offset over the members seen (None: nobody settled was seen)."""
        if not self.offsets:
            return None
        return np.median(np.asarray([self.offsets[j] for j in sorted(self.offsets)]), axis=0)

    def finish(self) -> Generator[Request, object, None]:
        """After an unhampered leg: one short move by the correction, if worth it."""
        ctx = self.ctx
        o = self.correction()
        if o is None:
            return
        goal = ctx.slot - ctx.position() + o
        d = float(np.hypot(*goal))
        ctx.log.append(f"closed transit: {len(self.offsets)} settled seen, fix {d:.2f} m")
        if d < FIX_MIN * eps_tr(ctx.sc):
            return
        h = heading_of(goal)
        yield Move(d, h, ctx.watch(h, d))


__all__ = ["FIX_MIN", "LegFix"]
