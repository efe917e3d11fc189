"""Sharing's bit sets against the set-based bookkeeping they replaced (a reference below):
on random sequences of tables completed and heartbeats heard (digests agreeing, differing,
changing, bitmaps growing or reordered) the gate ``agreed`` is never open where the
reference's is shut unless the evidence is still true, ``conflict`` and ``have`` are equal,
and ``lacking`` is exactly the held-and-not-had origins."""

import numpy as np
import pytest

from shoal.vehicle import acoustic as ac
from shoal.vehicle.share import Sharing

EPOCH = (1, 1)


class Ref:
    """The former set-based rules (latest bitmap per member, vouched rebuilt each time)."""

    def __init__(self, roster, me):
        self.roster, self.me = roster, me
        self.tables, self.announced, self.agree_of, self.digest = set(), {}, {}, None
        self.ever = set()  # every (member, digest, agree set) ever announced: the evidence

    def vouched(self):
        if self.digest is None:
            return set()
        v = {self.me}
        for m, d in self.announced.items():
            if d == self.digest:
                v |= {m} | self.agree_of.get(m, set())
        return v

    def vouched_ever(self):
        """Members shown by *any* heartbeat ever to have announced my digest."""
        if self.digest is None:
            return set()
        v = {self.me} | {m for m, d in self.announced.items() if d == self.digest}
        for m, d, ag in self.ever:
            if d == self.digest and self.announced.get(m) == self.digest:
                v |= {m} | ag
        return v


def heartbeat(roster, digest, have, agree):
    n = len(roster)
    return ac.Heartbeat(EPOCH, "share", False, digest, n,
                        tuple(v in have for v in roster), tuple(v in agree for v in roster))


@pytest.mark.parametrize("seed", range(25))
def test_bit_sets_match_the_set_rules(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 12))
    roster = tuple(range(1, n + 1))
    me = int(rng.integers(1, n + 1))
    sh, ref = Sharing(EPOCH, roster, me), Ref(roster, me)
    good = 0  # a member announces good, or (rarely) bad: the digest mine will have
    for _ in range(120):
        if rng.random() < 0.25 and len(ref.tables) < n:  # a table completes
            v = int(rng.choice([v for v in roster if v not in ref.tables]))
            sh._complete(v, ((v, 0.0, 0.0),))
            ref.tables.add(v)
            if len(ref.tables) == n:
                ref.digest = sh.digest
                good = sh.digest
        else:  # a heartbeat of some member
            src = int(rng.choice([v for v in roster if v != me]))
            digest = 0 if rng.random() < 0.1 else (
                good or 77) if rng.random() < 0.85 else int(rng.integers(2, 50))
            have = {v for v in roster if rng.random() < 0.6}
            agree = {v for v in roster if rng.random() < 0.5}
            hb = heartbeat(roster, digest, have, agree)
            sh.on_heartbeat(src, hb)
            if digest:
                ref.announced[src] = digest
                ref.agree_of[src] = agree
                ref.ever.add((src, digest, frozenset(agree)))
            lack = sh.lacking(hb)
            assert lack == [v for v in roster if v in ref.tables and v not in have]
            skip = sum(1 << k for k, v in enumerate(roster) if v % 2)
            assert sh.lacking(hb, skip) == [v for v in lack if not v % 2]
        assert sh.have_bits() == tuple(v in ref.tables for v in roster)
        assert sh.conflict() == (ref.digest is not None and any(
            d != ref.digest for d in ref.announced.values()))
        # at least what the latest bitmaps show, at most what any heartbeat ever showed
        assert ref.vouched() <= sh.vouched <= ref.vouched_ever()
        assert sh.agree_bits() == tuple(v in sh.vouched for v in roster)
        if sh.agreed():
            assert ref.vouched_ever() >= set(roster)
