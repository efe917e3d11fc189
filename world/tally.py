"""What the world process's loop counts itself, for world.json (beside the World's report):
messages received per kind, drops per kind and reason, foreign outputs, liveliness changes,
the faults it applied from the bus, the vehicles declared stalled."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field


@dataclass
class Tally:
    received: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    drops: dict[str, dict[str, int]] = field(
        default_factory=lambda: defaultdict(lambda: defaultdict(int)))
    #: outputs on a vehicle's key that are not its process's numbering (a fuzzer, a replay)
    foreign: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    appeared: list[dict] = field(default_factory=list)
    vanished: list[dict] = field(default_factory=list)
    #: faults applied: from a Ctl on the bus, and the process faults of the schedule
    faults: list[dict] = field(default_factory=list)
    stalled: list[dict] = field(default_factory=list)

    def merged_drops(self, world_drops: dict | None) -> dict[str, dict[str, int]]:
        """The World's own drops plus the loop's, per kind and reason."""
        drops = {k: dict(v) for k, v in (world_drops or {}).items()}
        for kind, reasons in self.drops.items():
            for reason, n in reasons.items():
                drops.setdefault(kind, {})[reason] = drops.get(kind, {}).get(reason, 0) + n
        return drops
