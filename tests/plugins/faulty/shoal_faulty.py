"""Plugins that break their contracts on purpose (tests/plugins): each names how.

Importable once ``tests/plugins/faulty`` is on ``sys.path`` (the tests prepend it)."""

from __future__ import annotations

import itertools

import numpy as np

from shoal.pattern import Slots
from shoal.vehicle.loopctl import Decision, LoopController
from shoal.vehicle.primitives import Move, Wait

BAD_VEHICLE = 2  # the vehicle whose controller misbehaves


class _PerVehicle(LoopController):
    """A LoopController whose decide() also knows the vehicle id (``bad(s, me)``)."""

    def bad(self, s, me):
        return Decision(step=(0.0, 0.0), stop=True, error=0.0)

    def mission(self, ctx):
        outer, me = self, ctx.me

        class One(LoopController):
            def decide(self, s):
                return outer.bad(s, me)
        return One(self.sc).mission(ctx)


class Raises(_PerVehicle):
    """Vehicle 2's decide() raises on its second loop."""

    def bad(self, s, me):
        if me == BAD_VEHICLE and s.loop >= 2:
            raise RuntimeError("boom in decide")
        return Decision(step=(0.1, 0.0), stop=s.loop >= 3, error=0.0)


class NanStep(_PerVehicle):
    """Vehicle 2's decide() returns a NaN step."""

    def bad(self, s, me):
        nan = me == BAD_VEHICLE
        return Decision(step=(float("nan") if nan else 0.0, 0.0), stop=not nan, error=0.0)


class NanMove:
    """A raw controller: vehicle 2 yields Move(NaN) (the others arrive at once)."""

    def __init__(self, sc):
        pass

    def mission(self, ctx):
        yield Wait(1.0)
        if ctx.me == BAD_VEHICLE:
            yield Move(float("nan"), 0.0)
        return "arrived"


class NotPermutation:
    """An assigner that sends every vehicle to slot 0."""

    def __init__(self, sc):
        pass

    def assign(self, starts, slots, keys):
        return np.zeros(len(starts), dtype=np.int64)


class AssignRaises:
    def __init__(self, sc):
        pass

    def assign(self, starts, slots, keys):
        raise ZeroDivisionError("assigner failed")


class TooFewSlots:
    """A pattern that gives one slot fewer than asked."""

    def __init__(self, sc):
        pass

    def slots(self, n):
        return Slots(xy=np.zeros((max(n - 1, 0), 2)), parent=(None,) * max(n - 1, 0))


class NoSlots:
    """Not a pattern: no slots()."""

    def __init__(self, sc):
        pass


class BruteForce:
    """Minimum total distance by trying every permutation (an oracle for n <= 7)."""

    def __init__(self, sc=None):
        pass

    def assign(self, starts, slots, keys):
        n = len(starts)
        d = np.hypot(*(starts[:, None, :] - slots[None, :, :]).transpose(2, 0, 1))
        best = min(itertools.permutations(range(n)), key=lambda p: d[np.arange(n), p].sum())
        return np.asarray(best)
