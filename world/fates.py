"""The channel's per-packet fate table: every decided packet, columnar.

A long run decides millions of packets, so fates are kept as typed arrays (pid, src, dst,
t, code) with a code per reason (0 = delivered), not as objects; :meth:`FateTable.fates`
builds :class:`shoal.world.packets.Fate` objects on demand for small runs and tests.
"""

from __future__ import annotations

from array import array

import numpy as np

from .packets import Fate

DELIVERED = "delivered"


class FateTable:
    """Decided packets in the order decided, and the reason of each code."""

    def __init__(self) -> None:
        self._pid, self._src, self._dst = array("q"), array("q"), array("q")
        self._t, self._code = array("d"), array("h")
        self._codes: dict[str, int] = {DELIVERED: 0}
        self._names: list[str] = [DELIVERED]

    def code(self, reason: str) -> int:
        """The code of ``reason`` (a new reason gets the next number)."""
        code = self._codes.get(reason)
        if code is None:
            code = self._codes[reason] = len(self._names)
            self._names.append(reason)
        return code

    def append(self, pids, srcs, dsts, ts, code: int) -> None:
        """Append decided packets (lists or numpy columns), all with ``code``."""
        if isinstance(pids, np.ndarray):
            self._pid.frombytes(pids.astype(np.int64).tobytes())
            self._src.frombytes(np.asarray(srcs, dtype=np.int64).tobytes())
            self._dst.frombytes(np.asarray(dsts, dtype=np.int64).tobytes())
            self._t.frombytes(np.asarray(ts, dtype=np.float64).tobytes())
        else:
            self._pid.extend(pids)
            self._src.extend(srcs)
            self._dst.extend(dsts)
            self._t.extend(ts)
        self._code.extend([code] * len(pids))

    def fates(self) -> list[Fate]:
        names = self._names
        return [Fate(p, s, d, t, None if c == 0 else names[c]) for p, s, d, t, c in
                zip(self._pid, self._src, self._dst, self._t, self._code, strict=True)]

    def arrays(self) -> dict[str, np.ndarray]:
        return {"pid": np.frombuffer(self._pid, dtype=np.int64).copy(),
                "src": np.array(self._src, dtype=np.int64),
                "dst": np.array(self._dst, dtype=np.int64),
                "t": np.frombuffer(self._t, dtype=np.float64).copy(),
                "code": np.array(self._code, dtype=np.int16),
                "reasons": np.array(self._names, dtype=object)}
