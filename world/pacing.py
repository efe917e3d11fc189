"""Pacing the world: the real-time factor cap (:class:`Pacer`) and the account of what held
each wall second back (:class:`Limits`, reported in world.json and on the Clock).  The only
module of the world loop that reads the wall clock (passed in, so tests may fake it).
"""

from __future__ import annotations

import time
from collections import defaultdict


class Pacer:
    """Sleep until ``wall - wall0 >= t_sim / rtf`` (``rtf`` a cap; ``inf``: never sleep);
    report the achieved real-time factor."""

    def __init__(self, rtf: float, clock=time.monotonic, sleep=time.sleep):
        self.rtf, self.clock, self.sleep = rtf, clock, sleep
        self.wall0 = clock()

    def elapsed(self) -> float:
        return self.clock() - self.wall0

    def wait(self, t_sim: float) -> float:
        """Sleep while ahead of the cap; the seconds slept."""
        ahead = t_sim / self.rtf - self.elapsed()
        if ahead > 0:
            self.sleep(ahead)
            return ahead
        return 0.0

    def achieved(self, t_sim: float) -> float:
        wall = self.elapsed()
        return t_sim / wall if wall > 0 else 0.0



class Limits:
    """Wall seconds charged to what held the world back: "world" (stepping and publishing),
    "rtf cap" (sleeping to the cap), "vehicle N", "recorder"; :meth:`current` is the top
    one over the last second, for the Clock."""

    def __init__(self, window_s: float = 1.0):
        self.total: dict[str, float] = defaultdict(float)
        self.recent: dict[str, float] = defaultdict(float)
        self.window_s, self._acc, self._current = window_s, 0.0, ""

    def charge(self, who: str, seconds: float) -> None:
        if seconds <= 0:
            return
        self.total[who] += seconds
        self.recent[who] += seconds
        self._acc += seconds
        if self._acc >= self.window_s:
            self._current = max(self.recent, key=self.recent.get)
            self.recent.clear()
            self._acc = 0.0

    def current(self) -> str:
        return self._current or (max(self.recent, key=self.recent.get) if self.recent else "")

    def totals(self) -> dict[str, float]:
        return {k: round(v, 4) for k, v in sorted(self.total.items(), key=lambda kv: -kv[1])}

    def top(self) -> str:
        vehicles = sum(v for k, v in self.total.items() if k.startswith("vehicle"))
        groups = {"world": self.total.get("world", 0.0), "rtf cap": self.total.get("rtf cap", 0.0),
                  "recorder": self.total.get("recorder", 0.0), "vehicles": vehicles}
        return max(groups, key=groups.get) if any(groups.values()) else ""


