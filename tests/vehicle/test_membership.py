"""Liveness (direct and two-hop), the coordinator rule and the epoch order."""

import itertools

from shoal.vehicle.membership import Membership, epoch_key, newer

ROSTER = (1, 2, 3, 4)


def test_direct_and_reported_liveness_expire():
    m = Membership(me=2, lost_after_s=10.0)
    m.grace(ROSTER, 0.0)
    m.heard(3, 5.0)
    m.report(3, 5.0, ROSTER, (False, False, False, True))  # 3 hears 4 directly
    assert m.live(ROSTER, 9.0) == [1, 2, 3, 4]
    assert m.lost(ROSTER, 12.0) == [1]  # 1 silent since the grace at t=0
    assert m.alive(4, 14.0)  # only through 3's report
    assert m.lost(ROSTER, 15.1) == [1, 3, 4]  # 3 silent, so its report no longer counts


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


def test_alive_bits_are_direct_only_within_half_the_timeout():
    m = Membership(me=1, lost_after_s=10.0)
    m.heard(2, 0.0)
    m.heard(3, 4.0)
    m.report(3, 4.0, ROSTER, (True, True, True, True))
    assert m.alive_bits(ROSTER, 8.0) == (True, False, True, False)
