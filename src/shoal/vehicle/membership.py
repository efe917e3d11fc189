"""Who is alive, who coordinates, which epoch is newer (heartbeats, loss, rejoin).

A vehicle learns that a peer is gone only from the channel: its packets stop arriving.
Each vehicle keeps, for every member ``v``, one number: ``evidence[v]``, the latest sim
time at which ``v`` is known to have been alive.  It comes from a packet heard from ``v``
(``t``), or from a heartbeat of ``k`` heard at ``t`` reporting ``v`` in age bucket ``b``
(``t - (b + 1) * res``, ``res = lost_after_s / 2**age_bits``), and is the maximum over
everything heard so far.  The bound on the age of the freshest evidence is then
``now - evidence[v]``.  It advertises its own bounds in its heartbeats, so liveness travels
any number of hops: a vehicle out of acoustic range of a peer still sees it alive through
the chain between them.  Every hop can only *add* age (buckets round up, time passes), so a
dead vehicle cannot be kept alive by a cycle of reports; it is declared lost (bound >=
``lost_after_s``) after at most ``lost_after_s`` plus one bucket per hop.

Keeping one number per member (instead of every source's latest report) is O(N) memory and
O(1) per query.  Evidence is folded in lazily: a heartbeat's report is queued (a reference
to its decoded ages, shared by every receiver of the broadcast) and a packet heard marks its
sender; the next query folds the queue with one whole-array maximum per roster, so a
vehicle hearing dozens of heartbeats between two queries pays one numpy pass, not one per
heartbeat.  The result is the same: a maximum does not depend on the order it is taken in.  It is never staler than the minimum over each source's latest report, and
may be fresher: an older report that claimed fresher evidence than the source's newest one
(a bucket rounded up, a hop dropped) stays a valid bound, because "alive at t" does not
expire.  docs/scaling.md ("In-process") measures why this matters at 1000 vehicles.

Roster changes are never decided by everybody: the *coordinator* - the lowest live member
of the current epoch in this vehicle's view - opens a new epoch ``(n + 1, coordinator)``
with its roster.  Epochs are ordered by number, then by the lower coordinator id, so two
coordinators that both act (a partition) produce distinct, ordered epochs.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable, Sequence

import numpy as np

from .acoustic import Epoch

#: reports queued before they are folded in anyway (bounds the memory held)
MAX_QUEUED = 128
#: heartbeats whose report offsets are memoised (shared by every receiver of a broadcast)
OFFSETS_CACHE = 4096
_offsets: OrderedDict[tuple[int, int, float], tuple[np.ndarray, np.ndarray]] = OrderedDict()


def report_offsets(ages: np.ndarray, age_bits: int, lost_after_s: float) -> np.ndarray:
    """``-(b + 1) * res`` per member of one heartbeat's age buckets ``b`` (``-inf`` for the
    top bucket: no evidence), so the evidence a report heard at ``t`` gives is ``t +``
    this (the same float as ``t - (b + 1) * res``: IEEE subtraction adds the negation).

    A pure function of its arguments, memoised on the ages array object (decoded once per
    payload): the thousand receivers of a broadcast compute it once (docs/scaling.md)."""
    frozen = isinstance(ages, tuple) or (isinstance(ages, np.ndarray)
                                         and not ages.flags.writeable)
    key = (id(ages), int(age_bits), float(lost_after_s))
    hit = _offsets.get(key) if frozen else None
    if hit is not None and hit[0] is ages:
        _offsets.move_to_end(key)
        return hit[1]
    res, top = lost_after_s / 2 ** age_bits, 2 ** age_bits - 1
    b = np.asarray(ages, dtype=np.int64).reshape(-1)
    off = np.where(b < top, -((b + 1) * res), -np.inf)
    off.flags.writeable = False
    if not frozen:  # a mutable sequence may change under the same id: not memoised
        return off
    _offsets[key] = (ages, off)  # holds ``ages``: its id cannot be reused while cached
    if len(_offsets) > OFFSETS_CACHE:
        _offsets.popitem(last=False)
    return off


def epoch_key(e: Epoch) -> tuple[int, int]:
    """Sort key: a larger key is a newer epoch (number first, then the lower coordinator)."""
    return (e[0], -e[1])


def newer(a: Epoch, b: Epoch) -> bool:
    """Is epoch ``a`` newer than ``b``?"""
    return epoch_key(a) > epoch_key(b)


class Membership:
    """Liveness bookkeeping of one vehicle (times are sim seconds).

    ``evidence`` is indexed by vehicle id (grown on demand; ``-inf``: never any evidence).
    Rosters passed as the same tuple object again reuse their index array.
    """

    def __init__(self, me: int, lost_after_s: float, size: int = 0):
        self.me = int(me)
        self.lost_after_s = float(lost_after_s)
        self.last_heard: dict[int, float] = {}
        self._evidence = np.full(max(int(size), self.me) + 1, -np.inf)
        self._key: object = None
        self._idx = np.zeros(0, dtype=np.intp)
        self._dirty: set[int] = set()  # heard since the last fold
        # queued reports: id(roster index array) -> (it, id -> column, [(t, src, offsets)])
        self._queue: dict[int, tuple[np.ndarray, dict[int, int], list]] = {}
        self._cols_key: np.ndarray | None = None
        self._cols: dict[int, int] = {}
        self._queued = 0

    @property
    def evidence(self) -> np.ndarray:
        """Latest sim time each id is known to have been alive (-inf: never), by id."""
        self._fold()
        return self._evidence

    # ---------------------------------------------------------------- plumbing
    def _grow(self, top: int) -> None:
        n = len(self._evidence)
        if top >= n:
            ev = np.full(max(top + 1, 2 * n), -np.inf)
            ev[:n] = self._evidence
            self._evidence = ev

    def _fold(self) -> None:
        """Apply what was heard and reported since the last query."""
        ev = self._evidence
        if self._dirty:
            ids = np.fromiter(self._dirty, dtype=np.intp, count=len(self._dirty))
            t = np.fromiter((self.last_heard[v] for v in self._dirty), dtype=float,
                            count=len(ids))
            self._grow(int(ids.max()))
            ev = self._evidence
            ev[ids] = np.maximum(ev[ids], t)
            self._dirty.clear()
        for idx, cols, reps in self._queue.values():
            val = np.stack([off for _, _, off in reps])  # reports x roster
            val += np.array([t for t, _, _ in reps])[:, None]
            own = [(r, cols[s]) for r, (_, s, _) in enumerate(reps) if s in cols]
            if own:  # a source's report of itself is no evidence (it was heard directly)
                rows, cs = zip(*own, strict=True)
                val[list(rows), list(cs)] = -np.inf
            ev[idx] = np.maximum(ev[idx], val.max(axis=0))
        self._queue.clear()
        self._queued = 0

    def _index(self, roster: Iterable[int]) -> np.ndarray:
        """The ids of ``roster`` as an index array (cached for the same tuple object)."""
        if roster is self._key:
            return self._idx
        idx = np.fromiter(roster, dtype=np.intp)
        if idx.size:
            if idx.min() < 0:
                raise ValueError("vehicle ids are >= 0")
            self._grow(int(idx.max()))
        if isinstance(roster, tuple):
            self._key, self._idx = roster, idx
        return idx

    def _columns(self, idx: np.ndarray) -> dict[int, int]:
        """id -> position in ``idx`` (cached with the roster's index array)."""
        if idx is not self._cols_key:
            self._cols_key, self._cols = idx, {v: k for k, v in enumerate(idx.tolist())}
        return self._cols

    def _ages(self, idx: np.ndarray, now: float) -> np.ndarray:
        age = now - self.evidence[idx]  # (folds the queue)
        age[idx == self.me] = 0.0
        return age

    # ---------------------------------------------------------------- evidence in
    def heard(self, src: int, now: float) -> None:
        if src != self.me:
            t = self.last_heard.get(src)
            if t is None or now > t:
                self.last_heard[src] = now
            self._dirty.add(src)

    def report(self, src: int, now: float, roster: Sequence[int], ages: Sequence[int],
               age_bits: int) -> None:
        """``src``'s heartbeat: its age bucket of every roster member (top: none)."""
        if not age_bits or src == self.me:
            return
        idx = self._index(roster)
        off = report_offsets(ages, age_bits, self.lost_after_s)
        if off.shape != idx.shape:
            raise ValueError(f"{off.size} ages for a roster of {idx.size}")
        q = self._queue.get(id(idx))
        if q is None:
            q = self._queue[id(idx)] = (idx, self._columns(idx), [])
        q[2].append((now, src, off))
        self._queued += 1
        if self._queued >= MAX_QUEUED:
            self._fold()

    def grace(self, members: Iterable[int], now: float) -> None:
        """Give every member a full ``lost_after_s`` from ``now`` (a new epoch starts)."""
        members = tuple(members)
        for v in members:
            self.last_heard[v] = max(now, self.last_heard.get(v, now))
        idx = self._index(members)
        ev = self.evidence
        ev[idx] = np.maximum(ev[idx], now)

    # ---------------------------------------------------------------- queries
    def age(self, v: int, now: float) -> float:
        """Upper bound on the age of the freshest evidence that ``v`` is alive (inf: none)."""
        if v == self.me:
            return 0.0
        ev = self.evidence
        return float(now - ev[v]) if 0 <= v < len(ev) else float("inf")

    def direct(self, v: int, now: float, window: float) -> bool:
        t = self.last_heard.get(v)
        return v == self.me or (t is not None and now - t <= window)

    def alive(self, v: int, now: float) -> bool:
        return self.age(v, now) < self.lost_after_s

    def ages(self, roster: Sequence[int], now: float, age_bits: int) -> tuple[int, ...]:
        """Age buckets to advertise (rounded down; the receiver adds one bucket)."""
        if not age_bits:
            return ()
        res, top = self.lost_after_s / 2 ** age_bits, 2 ** age_bits - 1
        age = np.minimum(self._ages(self._index(roster), now), 2.0 * self.lost_after_s)
        return tuple(np.minimum(top, age // res).astype(np.int64).tolist())

    def _alive_mask(self, roster: Iterable[int], now: float) -> tuple[np.ndarray, np.ndarray]:
        idx = self._index(roster)
        return idx, self._ages(idx, now) < self.lost_after_s

    def live(self, roster: Iterable[int], now: float) -> list[int]:
        idx, ok = self._alive_mask(roster, now)
        return np.sort(idx[ok]).tolist()

    def lost(self, roster: Iterable[int], now: float) -> list[int]:
        idx, ok = self._alive_mask(roster, now)
        return np.sort(idx[~ok]).tolist()

    def coordinator(self, roster: Iterable[int], now: float) -> int | None:
        """Lowest live member of ``roster`` (this vehicle counts as live), None if empty."""
        idx, ok = self._alive_mask(roster, now)
        return int(idx[ok].min()) if ok.any() else None
