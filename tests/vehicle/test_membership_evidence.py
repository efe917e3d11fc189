"""The one-number-per-member liveness bound against brute-force oracles.

Oracle: keep every packet heard and every heartbeat report ever; the bound on the age of
the freshest evidence of ``v`` is the minimum, over all of them, of ``now - t_heard`` and
``(b + 1) * res + now - t_report``.  ``Membership`` must equal it (it is the same bound
kept as a running maximum of times), and must never be staler than the bound of the
previous implementation (the minimum over each source's *latest* report only)."""

import math

import numpy as np
import pytest

from shoal.vehicle.membership import Membership

LOST = 16.0


class Oracle:
    def __init__(self, me):
        self.me, self.heards, self.reports, self.latest = me, [], [], {}

    def heard(self, src, now):
        if src != self.me:
            self.heards.append((src, now))

    def report(self, src, now, roster, ages, bits):
        if not bits or src == self.me:
            return
        res, top = LOST / 2 ** bits, 2 ** bits - 1
        rep = (now, {v: (b + 1) * res for v, b in zip(roster, ages, strict=True)
                    if b < top and v != src})
        self.reports.append(rep)
        self.latest[src] = rep

    def age(self, v, now, latest_only=False):
        if v == self.me:
            return 0.0
        best = min((now - t for s, t in self.heards if s == v), default=math.inf)
        reps = self.latest.values() if latest_only else self.reports
        for t_rep, ub in reps:
            if v in ub:
                best = min(best, ub[v] + now - t_rep)
        return best


@pytest.mark.parametrize("seed", range(8))
def test_bound_equals_the_all_reports_oracle_and_is_never_staler(seed):
    rng = np.random.default_rng(seed)
    n, me = 12, int(rng.integers(1, 13))
    roster = tuple(range(1, n + 1))
    m, o = Membership(me, LOST), Oracle(me)
    m.grace(roster, 0.0)
    for v in roster:
        o.heard(v, 0.0)
    t = 0.0
    for _ in range(300):
        t += float(rng.exponential(0.4))
        src = int(rng.integers(1, n + 1))
        m.heard(src, t)
        o.heard(src, t)
        if rng.random() < 0.6:
            bits = int(rng.choice([0, 1, 2, 4]))
            ages = tuple(int(x) for x in rng.integers(0, 2 ** bits, n)) if bits else ()
            m.report(src, t, roster, ages, bits)
            o.report(src, t, roster, ages, bits)
        probe = t + float(rng.uniform(0, 20))
        for v in roster:
            want = o.age(v, probe)
            assert m.age(v, probe) == pytest.approx(want, abs=1e-9)
            assert m.age(v, probe) <= o.age(v, probe, latest_only=True) + 1e-9
        assert m.live(roster, probe) == [v for v in roster if o.age(v, probe) < LOST]
        assert m.lost(roster, probe) == [v for v in roster if o.age(v, probe) >= LOST]
        for bits in (1, 2, 4):
            res, top = LOST / 2 ** bits, 2 ** bits - 1
            want = tuple(min(top, int(a // res)) if a < math.inf else top
                         for a in (o.age(v, probe) for v in roster))
            got = m.ages(roster, probe, bits)
            # equal except where the float bound sits exactly on a bucket edge
            assert all(g == w or abs(o.age(v, probe) / res - round(o.age(v, probe) / res))
                       < 1e-9 for g, w, v in zip(got, want, roster, strict=True))


def test_unknown_ids_and_rosters_of_any_iterable():
    m = Membership(me=5, lost_after_s=LOST)
    assert m.age(900, 1.0) == math.inf and not m.alive(900, 1.0)
    m.heard(900, 2.0)  # the evidence array grows
    assert m.age(900, 3.0) == 1.0
    assert m.live({900, 5, 7}, 3.0) == [5, 900] and m.lost([7, 900], 3.0) == [7]
    assert m.coordinator((), 3.0) is None and m.coordinator([7], 3.0) is None
    with pytest.raises(ValueError):
        m.report(900, 3.0, (5, 7), (1,), 2)


def test_report_offsets_are_the_formula_and_never_stale_for_mutable_ages():
    from shoal.vehicle.membership import report_offsets

    rng = np.random.default_rng(3)
    for bits in (1, 2, 4):
        top = 2 ** bits - 1
        ages = rng.integers(0, top + 1, 50)
        ages.flags.writeable = False
        off = report_offsets(ages, bits, LOST)
        want = [-((b + 1) * (LOST / 2 ** bits)) if b < top else -math.inf for b in ages]
        assert off.tolist() == want and report_offsets(ages, bits, LOST) is off  # memoised
        t = 123.456  # t + offset is the very float t - (b + 1) * res
        assert (t + off).tolist() == [t - (b + 1) * (LOST / 2 ** bits) if b < top else -math.inf
                                      for b in ages]
    mutable = [0, 1, 2]
    first = report_offsets(mutable, 2, LOST).tolist()
    mutable[0] = 3  # the same list object, changed: must not be served from the memo
    assert report_offsets(mutable, 2, LOST).tolist() == [-math.inf] + first[1:]
