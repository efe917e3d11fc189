"""Progress of a run on a terminal: one line, redrawn, at most a few times a second.

    t=  123.4 s  rtf 19.8x  scan 0 share 0 transit 2 adwcc 1 arrived 3  err d 12% phi 30%

Sim time (world clock), the achieved real-time factor (sim seconds per wall second over the
last few seconds), how many vehicles are in each phase (latest Status), and the current
formation error: the paper's Table-1 maxima computed from the latest ground truth and the
plan the vehicles report.  When stdout is not a terminal nothing is drawn (the final
table is printed by the caller).  Wall times are passed in: no clock is read here.
"""

from __future__ import annotations

from collections import deque
from typing import TextIO

PHASE_ORDER = ("scan", "share", "plan", "transit", "adwcc", "consensus", "arrived", "lost",
               "rejoin")


def format_phases(counts: dict[str, int]) -> str:
    known = [f"{p} {counts[p]}" for p in PHASE_ORDER if counts.get(p)]
    other = [f"{p} {n}" for p, n in sorted(counts.items()) if p not in PHASE_ORDER and n]
    return " ".join(known + other) or "waiting"


def format_line(t: float, rtf: float | None, counts: dict[str, int], err: tuple | None,
                count: int, limit: str = "") -> str:
    """``limit``: what held the world back lately (``Clock.limit``, docs/sync.md)."""
    rtf_s = f"{rtf:5.1f}x" if rtf is not None else "   - x"
    if err is None or err[0] is None:
        err_s = "err -"
    else:
        err_s = f"err d {100 * err[0]:.0f}% phi {100 * err[1]:.0f}%"
    seen = sum(counts.values())
    lim = f" ({limit})" if limit else ""
    return f"t={t:8.1f} s  rtf {rtf_s}{lim}  [{seen}/{count}] {format_phases(counts)}  {err_s}"


class Progress:
    """Redraws one status line on ``stream`` when it is a TTY (``enabled``)."""

    def __init__(self, stream: TextIO, enabled: bool | None = None, interval_s: float = 0.25):
        self.stream = stream
        self.enabled = stream.isatty() if enabled is None else enabled
        self.interval_s = interval_s
        self._last_draw = -1e9
        self._width = 0
        self._window: deque[tuple[float, float]] = deque(maxlen=64)

    def rtf(self, wall: float, t: float) -> float | None:
        """Achieved real-time factor over the last ~5 wall seconds."""
        self._window.append((wall, t))
        while len(self._window) > 2 and wall - self._window[0][0] > 5.0:
            self._window.popleft()
        (w0, t0), (w1, t1) = self._window[0], self._window[-1]
        return (t1 - t0) / (w1 - w0) if w1 - w0 > 0.2 else None

    def due(self, wall: float) -> bool:
        return self.enabled and wall - self._last_draw >= self.interval_s

    def draw(self, wall: float, line: str) -> None:
        if not self.enabled:
            return
        self._last_draw = wall
        pad = max(0, self._width - len(line))
        self.stream.write("\r" + line + " " * pad)
        self.stream.flush()
        self._width = len(line)

    def message(self, text: str) -> None:
        """Print a line above the progress line (or plainly when not a TTY)."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0
