"""A slot nobody can reach is reported, and the swarm re-plans without it (issue #14 item 3;
a deviation: the paper has no such report).

A loop that ends *slot blocked* (:mod:`.loop`: the slot lies on or by a rock no table
carried at plan time) used to stop by the rock for good ("arrived, slot blocked") - the
pattern then holds a hole and a bent neighbourhood.  With ``strategy.blocked_slot =
"replan"`` the vehicle instead

1. keeps the vector to its slot (dead-reckoned, compass-aligned: the frame of its table
   entries, :mod:`.rocks`) as a *report*;
2. asks for a new epoch (a ``Join`` with reason ``JOIN_CONFLICT`` in its epoch, which the
   coordinator already answers by opening one: no new packet, older vehicles understand
   it; :meth:`.coordination.Epochs.ask_replan`), again every ``RETRY_S`` up to ``ASKS``
   times while the epoch stays the same, and then gives up and reports arrived (today's
   end);
3. in the new epoch its rescan's table carries the reported slot as a rock point, first of
   its :data:`.rocks.MAX_ENTRIES` (with the rock points the scan saw by it): every member
   plans from the same agreed tables, so every member's pose search
   (:mod:`.posing`) keeps every slot ``hull_clearance`` off that point - the same plan at
   every member, deterministic.

While it waits for the epoch it does not report "arrived" (the run would end with the
hole).  Each vehicle reports at most ``MAX_REPORTS`` times in a run, so the swarm re-plans
at most that many times per vehicle: no loop of re-plans.
"""

from __future__ import annotations

from shoal import policy
from shoal.scenario import Scenario

from .port import Port
from .rocks import MAX_ENTRIES, ROCK

MAX_REPORTS = 1
RETRY_S = 15.0  # s: ask again while no new epoch came
ASKS = 3


class BlockedSlot:
    """The report of one vehicle (module doc); owns the timer ``replan``."""

    def __init__(self, port: Port, sc: Scenario, ask, give_up):
        self.p, self.sc, self._ask, self._give_up = port, sc, ask, give_up
        self.reports = 0
        self.hint: tuple[float, float] | None = None
        self._asks = 0
        self._epoch = None

    def timers(self) -> dict:
        return {"replan": self._on_timer}

    def report(self, ctx) -> bool:
        """After a mission: True (and a new epoch asked) if its slot was blocked."""
        if not policy.of(self.sc).replan_blocked or ctx is None or not ctx.slot_blocked \
                or self.reports >= MAX_REPORTS:
            return False
        self.reports += 1
        v = ctx.slot - ctx.position()
        self.hint = (float(v[0]), float(v[1]))
        self._epoch, self._asks = self.p.epoch, 0
        self.p.counters["slot_reports"] += 1
        ctx.log.append(f"slot blocked: reported ({v[0]:.2f}, {v[1]:.2f}), re-plan asked")
        self._on_timer()
        return True

    def _on_timer(self) -> None:
        if self._epoch is None or self.p.epoch != self._epoch:
            self._epoch = None
            return
        if self._asks >= ASKS:
            self._epoch = None
            self._give_up()
            return
        self._asks += 1
        self._ask()
        self.p.timer("replan", self.p.now + RETRY_S)

    def entries(self, rock: list) -> list:
        """The rock entries of a new table: the report first (once), then the scan's."""
        if self.hint is None:
            return rock
        out = [(ROCK, *self.hint)] + list(rock)[:MAX_ENTRIES - 1]
        self.hint, self._epoch = None, None
        return out
