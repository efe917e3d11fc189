"""Liveness (direct and two-hop), the coordinator rule and the epoch order."""

import itertools

from shoal.vehicle.membership import Membership, epoch_key, newer

ROSTER = (1, 2, 3, 4)


def test_direct_and_reported_liveness_expire():
    m = Membership(me=2, lost_after_s=16.0)
    m.grace(ROSTER, 0.0)
    m.heard(3, 5.0)
    m.report(3, 5.0, ROSTER, (15, 15, 0, 1), 4)  # 3 heard 4 within 1..2 s (res 1 s)
    assert m.live(ROSTER, 9.0) == [1, 2, 3, 4]
    assert m.age(4, 9.0) == 2.0 + 4.0  # bucket 1 -> at most 2 s, plus 4 s since the report
    assert m.lost(ROSTER, 16.5) == [1]  # 1 silent since the grace at t=0
    assert m.alive(4, 18.9) and not m.alive(4, 19.0)  # only through 3's report


def test_reports_travel_hops_but_a_cycle_cannot_keep_the_dead_alive():
    lost_after, bits = 16.0, 4
    a, b = Membership(1, lost_after), Membership(2, lost_after)
    a.heard(9, 0.0)  # 9 is heard once by 1, then dies
    t = 0.0
    for _ in range(40):  # 1 and 2 keep exchanging heartbeats every 0.5 s
        t += 0.5
        b.report(1, t, (1, 2, 9), a.ages((1, 2, 9), t, bits), bits)
        a.report(2, t, (1, 2, 9), b.ages((1, 2, 9), t, bits), bits)
        # the bound never claims fresher evidence than really exists (heard at t = 0)
        assert a.age(9, t) >= t - 1e-9 and b.age(9, t) >= t - 1e-9
        assert b.alive(9, t) == (b.age(9, t) < lost_after)
    assert not a.alive(9, t) and not b.alive(9, t)


def test_coordinator_is_the_lowest_live_member_and_self_counts():
    m = Membership(me=3, lost_after_s=10.0)
    m.grace(ROSTER, 0.0)
    assert m.coordinator(ROSTER, 5.0) == 1
    assert m.coordinator(ROSTER, 11.0) == 3  # everyone else silent: me
    m.heard(2, 11.0)
    assert m.coordinator(ROSTER, 12.0) == 2


def test_epoch_order_is_total_and_prefers_the_lower_coordinator():
    eps = [(0, 0), (1, 3), (1, 1), (2, 5), (2, 2)]
    assert sorted(eps, key=epoch_key) == [(0, 0), (1, 3), (1, 1), (2, 5), (2, 2)]
    for a, b in itertools.permutations(eps, 2):
        assert newer(a, b) != newer(b, a)
    assert not newer((1, 1), (1, 1))


def test_advertised_ages_round_down_and_unknown_is_top():
    m = Membership(me=1, lost_after_s=16.0)
    m.heard(2, 0.0)
    m.heard(3, 4.5)
    assert m.ages((1, 2, 3, 4), 8.0, 4) == (0, 8, 3, 15)
    assert m.ages((1, 2, 3, 4), 8.0, 1) == (0, 1, 0, 1)
    assert m.ages((1, 2), 8.0, 0) == ()
