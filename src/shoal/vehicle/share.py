"""The sharing phase of one epoch (Alg. 1 line 4) and the digest agreement before planning.

Each member of an epoch's roster contributes one neighbour table.  :class:`Sharing` holds
what this vehicle knows of the epoch: complete tables, partial fragments, the digests the
members announced, and who is known to agree with this vehicle's digest.

Safety rules (argued in docs/protocol.md):

* A vehicle's own table comes only from its own scan in this incarnation (never from a
  peer's copy), so a restarted vehicle cannot plan from where it used to be.
* A table is identified by (origin, epoch, version).  Once a vehicle holds a complete table
  of an origin for an epoch it never replaces it (first complete version wins), so each
  vehicle holds at most one set per epoch and announces at most one digest per epoch.
* The digest covers the epoch, the roster and every table (quantised as on the wire).
* :meth:`Sharing.agreed` - the gate to planning under ``strategy.commit = "agreed"`` (the
  default) -
  needs every roster table *and* evidence that every member announced the same digest:
  heard directly in its heartbeat, or reported in the ``agree`` bitmap of a member that
  announced that same digest.  Under ``"complete"`` (profile ``shoal``) :attr:`Sharing.complete`
  is the gate and :meth:`Sharing.conflict` is watched after the commit too
  (:mod:`shoal.vehicle.pace`; what that weakens: docs/protocol.md "Agreement").
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Iterable, Sequence

from .acoustic import Entry, Epoch, Heartbeat, TabFragment, mask_bits, quantise

#: partial versions kept per origin (a restarted vehicle may produce a second version)
MAX_VERSIONS = 4


def digest_of(epoch: Epoch, roster: Sequence[int], tables: dict[int, tuple[Entry, ...]]) -> int:
    """32-bit digest of an epoch's set of tables (never 0: 0 means "no digest yet")."""
    h = hashlib.blake2b(digest_size=8)
    h.update(struct.pack("<HH", *epoch))
    h.update(struct.pack(f"<{len(roster)}H", *roster))
    for origin in roster:  # one pack per origin (the same bytes as one per entry)
        ents = sorted(tables[origin])
        h.update(struct.pack(f"<HH{'Hhh' * len(ents)}", origin, len(ents),
                             *[v for j, x, y in ents for v in (j, round(x * 100),
                                                               round(y * 100))]))
    d = int.from_bytes(h.digest()[:4], "little")
    return d or 1


class Sharing:
    """What one vehicle knows of the sharing phase of one epoch.

    Sets over the roster are integer bit sets (bit k = k-th roster member): the tables held,
    the members vouched for, each member's latest ``agree`` bitmap, so a heartbeat of a
    1000-vehicle roster is taken with a few big-integer operations (docs/scaling.md).
    """

    def __init__(self, epoch: Epoch, roster: Iterable[int], me: int):
        self.epoch = epoch
        self.roster: tuple[int, ...] = tuple(sorted(set(int(v) for v in roster)))
        if me not in self.roster:
            raise ValueError(f"vehicle {me} is not in the roster {self.roster}")
        self.me = me
        self.index = {v: k for k, v in enumerate(self.roster)}
        self.full_mask = (1 << len(self.roster)) - 1
        self.tables: dict[int, tuple[Entry, ...]] = {}
        self.held_mask = 0  # tables held
        self._partial: dict[int, dict[int, dict[int, TabFragment]]] = {}
        self.announced: dict[int, int] = {}  # member -> latest digest it announced
        self._agree_of: dict[int, int] = {}  # member -> its latest agree bitmap
        self._differ: set[int] = set()  # members that announced another digest than mine
        self.vouched_mask = 0  # members known to have announced *my* digest
        self._digest: int | None = None
        self.duplicates = 0

    def _bit(self, v: int) -> int:
        return 1 << self.index[v]

    def members_of(self, mask: int) -> list[int]:
        """The roster members whose bit is set, in roster order."""
        out, roster = [], self.roster
        while mask:
            low = mask & -mask
            out.append(roster[low.bit_length() - 1])
            mask ^= low
        return out

    @property
    def vouched(self) -> set[int]:
        return set(self.members_of(self.vouched_mask))

    # ---------------------------------------------------------------- tables
    def set_own(self, entries: Iterable[Entry]) -> tuple[Entry, ...]:
        """Install this vehicle's own table (quantised as the wire carries it); returns it."""
        if self.me in self.tables:
            raise ValueError("own table already set for this epoch")
        own = tuple(sorted((int(j), quantise(x), quantise(y)) for j, x, y in entries))
        self._complete(self.me, own)
        return own

    def add_fragment(self, f: TabFragment) -> bool:
        """Take one fragment; True when it completed a table this vehicle did not hold."""
        if f.epoch != self.epoch or f.origin not in self.index or f.origin == self.me:
            return False  # never take the own table from others: a restarted vehicle's
            # old table describes where it was, not where it is
        if f.origin in self.tables:
            self.duplicates += 1
            return False
        versions = self._partial.setdefault(f.origin, {})
        if f.version not in versions and len(versions) >= MAX_VERSIONS:
            return False
        frags = versions.setdefault(f.version, {})
        if f.index in frags:
            self.duplicates += 1
            return False
        if frags and next(iter(frags.values())).nfrag != f.nfrag:
            return False
        frags[f.index] = f
        if len(frags) < f.nfrag:
            return False
        entries = f.entries if f.nfrag == 1 else tuple(
            e for k in range(f.nfrag) for e in frags[k].entries)
        if len(entries) != f.count:
            versions.pop(f.version)
            return False
        self._complete(f.origin, tuple(sorted(entries)))
        return True

    def _complete(self, origin: int, entries: tuple[Entry, ...]) -> None:
        self.tables[origin] = entries
        self.held_mask |= self._bit(origin)
        self._partial.pop(origin, None)
        if self.complete:
            self._digest = digest_of(self.epoch, self.roster, self.tables)
            self.announced[self.me] = self._digest
            self._differ = {m for m, dm in self.announced.items() if dm != self._digest}
            self._revouch()

    def _revouch(self) -> None:
        """``vouched`` from scratch: me, every member that announced my digest, and every
        member in the latest ``agree`` bitmap of one of those."""
        d, v = self._digest, self._bit(self.me)
        for m, dm in self.announced.items():
            if dm == d:
                v |= self._bit(m) | self._agree_of.get(m, 0)
        self.vouched_mask = v

    @property
    def complete(self) -> bool:
        return len(self.tables) == len(self.roster)

    @property
    def digest(self) -> int | None:
        return self._digest

    def missing(self) -> list[int]:
        return [v for v in self.roster if v not in self.tables]

    # ---------------------------------------------------------------- agreement
    def on_heartbeat(self, src: int, hb: Heartbeat) -> None:
        """Record a member's announcement (same epoch only).

        While the sender keeps announcing my digest its new ``agree`` bitmap is OR-ed into
        ``vouched``; only when a member's announced digest changes is ``vouched`` rebuilt
        from the latest bitmaps.  The OR may keep a member that a reordered, older bitmap
        of the sender no longer shows: still true (it did announce my digest), and one
        vehicle announces one digest per epoch, so the gate below keeps its meaning."""
        if hb.epoch != self.epoch or src not in self.index or hb.nroster != len(self.roster):
            return
        if not hb.digest:
            return
        prev = self.announced.get(src)
        self.announced[src] = hb.digest
        self._agree_of[src] = hb.agree_mask
        d = self._digest
        if d is None:
            return
        if hb.digest == d:
            self._differ.discard(src)
            if prev is None or prev == d:
                self.vouched_mask |= self._bit(src) | hb.agree_mask
                return
        else:
            self._differ.add(src)
            if prev != d:
                return
        self._revouch()

    def agreed(self) -> bool:
        """Every table held and every member known to have announced this digest."""
        return self._digest is not None and self.vouched_mask == self.full_mask

    def conflict(self) -> bool:
        """Some member announced a different digest for this epoch: no plan can be made
        from this epoch by everyone; a new epoch is needed."""
        return self._digest is not None and bool(self._differ)

    def have_bits(self) -> tuple[bool, ...]:
        return mask_bits(self.held_mask, len(self.roster))

    def agree_bits(self) -> tuple[bool, ...]:
        return mask_bits(self.vouched_mask, len(self.roster))

    def lacking(self, hb: Heartbeat, skip: int = 0) -> list[int]:
        """Origins whose table this vehicle holds and the heartbeat's sender lacks (those
        in the bit set ``skip`` left out)."""
        if hb.epoch != self.epoch or hb.nroster != len(self.roster):
            return []
        return self.members_of(self.held_mask & ~hb.have_mask & ~skip)
