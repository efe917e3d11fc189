"""The channel's timed impairments: partitions and bursts (the world's fault kinds).

Owned by :class:`shoal.world.channel.AcousticChannel`, which asks, for a transmission
starting at ``t``, which links are cut and how much a burst adds (docs/channel.md,
docs/reliability.md).  Pure python + numpy, no clock: times are sim seconds passed in.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

BURST_KINDS = ("loss", "delay", "duplicate", "reorder")


class Impairments:
    """At most one partition and one burst per kind, each active until its sim time."""

    def __init__(self, ids: frozenset) -> None:
        self._idset = ids
        self._partition: tuple[dict[int, int], int, bool, float] | None = None
        self._bursts: dict[str, tuple[float, float]] = {}

    def set_partition(self, groups: Iterable[Iterable[int]], one_way: bool, until: float) -> None:
        """Cut links between groups until sim time ``until`` (transmissions starting before).

        Vehicles in no group form an implicit last group.  Symmetric: a link is cut when its
        ends are in different groups.  One-way: only from an earlier group to a later one
        (``[[1, 2], [3]]``: 1 and 2 cannot reach 3, 3 still reaches 1 and 2).
        """
        member: dict[int, int] = {}
        groups = [list(g) for g in groups]
        for gi, g in enumerate(groups):
            for v in g:
                if int(v) not in self._idset or int(v) in member:
                    raise ValueError(f"partition group names vehicle {v} twice or unknown")
                member[int(v)] = gi
        self._partition = (member, len(groups), bool(one_way), float(until))

    def clear_partition(self) -> None:
        self._partition = None

    def set_burst(self, kind: str, value: float, until: float) -> None:
        """Until ``until``: add ``value`` to the loss / duplicate / reorder probability, or
        ``value`` seconds to every delay ("delay").  A new burst of a kind replaces the old."""
        if kind not in BURST_KINDS:
            raise ValueError(f"unknown burst kind {kind!r}; one of {BURST_KINDS}")
        self._bursts[kind] = (float(value), float(until))

    def active(self, kind: str, t: float) -> float:
        """What the burst of ``kind`` adds at sim time ``t`` (0 when none is active)."""
        b = self._bursts.get(kind)
        return b[0] if b is not None and t < b[1] else 0.0

    def cut(self, src: int, rx: np.ndarray, t: float) -> np.ndarray:
        """Which of the links ``src`` -> ``rx[k]`` a partition cuts at sim time ``t``."""
        if self._partition is None or t >= self._partition[3]:
            return np.zeros(len(rx), dtype=bool)
        member, rest, one_way, _ = self._partition
        gs = member.get(src, rest)
        gd = np.array([member.get(int(r), rest) for r in rx])
        return gs < gd if one_way else gs != gd
