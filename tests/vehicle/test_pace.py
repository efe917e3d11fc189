"""Heartbeat pacing, slot filling and the commit gate of the sharing phase (#16;
``strategy.share_pace``, ``strategy.commit``; shoal.vehicle.pace, docs/performance.md)."""

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal.vehicle import pace
from shoal.vehicle.mac import Tdma, make_mac, slot_s
from shoal.vehicle.radio import CONTROL, DATA, GUARD, TxQueue

sys.path.insert(0, str(Path(__file__).parent))
from harness import Harness  # noqa: E402
from test_share import ROSTER, full, hb, tables  # noqa: E402
from test_swarm import ALGO, assert_safe, make, planned_same_epoch  # noqa: E402

BITRATE = 500.0


def tdma(index=1, n=6):
    sc, _ = make(n, 0, channel={"collisions": "overlap"})
    return Tdma(index, n, slot_s(sc), 100.0 / 1500.0), sc


def drain(q: TxQueue, until: float, step: float = 0.05):
    """Pop the queue on a world-step clock (as the vehicle's tx timer would)."""
    out, t = [], 0.0
    while t <= until and len(q):
        out += [(t, p) for p, _ in q.pop_due(t)]
        t = round(t + step, 9)
    return out


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(8, 64), min_size=1, max_size=12), st.integers(0, 5))
def test_a_filled_slot_holds_only_packets_that_end_inside_it(sizes, index):
    """Whatever is queued, every release under slot filling lies inside the vehicle's own
    slot and ends there (airtime + the longest delay), and no packet is lost or doubled."""
    mac, _ = tdma(index)
    q = TxQueue(BITRATE, mac, fill=True)
    payloads = [bytes([k]) * s for k, s in enumerate(sizes)]
    for p in payloads:
        q.put(p, DATA)
    sent = drain(q, 40 * mac.frame)
    assert sorted(p for _, p in sent) == sorted(payloads)
    for t, p in sent:
        start = np.floor((t - index * mac.slot) / mac.frame + 1e-9) * mac.frame \
            + index * mac.slot
        air = 8 * len(p) / BITRATE
        assert start - 1e-9 <= t
        assert t + air + min(mac.prop, mac.slot - air) <= start + mac.slot + 1e-9


def test_fill_sends_a_short_packet_beside_a_long_one_without_starving_the_long_one():
    mac, _ = tdma(0)
    plain, filled = TxQueue(BITRATE, mac), TxQueue(BITRATE, mac, fill=True)
    for q in (plain, filled):
        q.put(bytes(24), DATA, "hb")  # 0.38 s
        q.put(bytes(63), DATA)        # 1.01 s: does not fit after the first in one slot
        q.put(bytes(20), DATA)        # 0.32 s: fits after the first
    p, f = drain(plain, 5 * mac.frame), drain(filled, 5 * mac.frame)
    frame_of = [lambda t: int(t // mac.frame)] * 2
    assert [len(x) for _, x in p] == [24, 63, 20]
    assert [frame_of[0](t) for t, _ in p] == [0, 1, 2]  # one packet per frame
    assert [len(x) for _, x in f] == [24, 20, 63]
    assert [frame_of[1](t) for t, _ in f] == [0, 0, 1]  # the long one still next frame


def test_heartbeat_gap_is_one_frame_under_slot_pacing_and_the_duty_rule_otherwise():
    mac, fresh = tdma(2)
    cost = mac.cost(0.4)
    # built when sent (hb_content = "sent"): kept queued, every own slot carries one
    assert pace.hb_gap(fresh, mac, cost, GUARD) == 0.0
    sc, _ = make(6, 0, channel={"collisions": "overlap"}, strategy={"hb_content": "queued"})
    assert pace.hb_gap(sc, mac, cost, GUARD) == pytest.approx(mac.frame, rel=1e-5)
    assert pace.hb_gap(sc, mac, cost, GUARD) < mac.frame
    duty, _ = make(6, 0, channel={"collisions": "overlap"}, strategy={"share_pace": "duty"})
    assert pace.hb_gap(duty, mac, cost, GUARD) == pace.HB_DUTY * GUARD * mac.frame
    csma, _ = make(6, 0, channel={"collisions": "overlap", "mac": "csma"})
    m = make_mac(1, csma)
    assert not pace.slotted(csma, m)  # the medium's cost is shared: the duty rule stays
    assert pace.hb_gap(csma, m, m.cost(0.4), GUARD) == pace.HB_DUTY * GUARD * m.cost(0.4)
    assert pace.hb_prio(False, CONTROL, DATA) == CONTROL
    assert pace.hb_prio(True, CONTROL, DATA) == DATA


def test_the_commit_gate_complete_set_against_agreement():
    tabs = tables(3)
    sh = full(1, tabs)
    assert sh.complete and not sh.agreed()  # nobody's digest heard yet
    complete, _ = make(4, 0, strategy={"commit": "complete"})
    agreed, _ = make(4, 0, strategy={"commit": "agreed"})  # the paper profile's
    assert pace.may_commit(complete, sh) and not pace.may_commit(agreed, sh)
    for v in ROSTER[1:]:
        sh.on_heartbeat(v, hb(full(v, tabs)))
    assert sh.agreed() and pace.may_commit(agreed, sh)


@pytest.mark.parametrize("seed", range(3))
def test_commit_on_the_complete_set_plans_the_same_everywhere(seed):
    """commit = "complete" on one shared TDMA medium with loss: every vehicle
    plans the same epoch's same set, and no later than it would after the agreement."""
    times = {}
    for commit in ("complete", "agreed"):
        sc, poses = make(6, seed, channel={"collisions": "overlap", "loss": 0.2},
                         strategy={"commit": commit})
        h = Harness(sc, poses, seed=seed, algo=ALGO)
        planned = {}

        def watch(h, planned=planned):
            for v, veh in h.vehicles.items():
                if veh.plan is not None:
                    planned.setdefault(v, h.t)
            return planned_same_epoch(h)

        h.run(900, stop=watch, every=0.1)
        assert planned_same_epoch(h), h.phases()
        assert_safe(h)
        assert len({h.vehicles[v].plan.digest for v in h.ids}) == 1
        times[commit] = max(planned.values())
    assert times["complete"] <= times["agreed"]


def test_a_conflict_after_an_early_commit_still_counts():
    """A committed vehicle (commit = "complete") that hears another digest for its epoch
    counts the conflict (and, coordinating, opens a new epoch); with "agreed" a committed
    vehicle had passed the agreement, so it does not look."""
    for commit, counted in (("complete", True), ("agreed", False)):
        sc, poses = make(4, 1, strategy={"commit": commit})
        h = Harness(sc, poses, seed=1, algo=ALGO)
        h.run(600, stop=planned_same_epoch)
        assert planned_same_epoch(h)
        v = h.vehicles[1]
        before = v.counters["conflicts"]
        sh = v.sharing
        other = hb(sh, digest=(sh.digest ^ 0x5A5A5A5A) or 1)
        v._on_hb(2, other)
        assert (v.counters["conflicts"] > before) is counted
