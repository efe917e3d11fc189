"""The settle wait that listens (#16, second round; ``strategy.settle_wait``;
shoal.vehicle.legclock, the heartbeat's plan-age byte in shoal.vehicle.acoustic)."""

import itertools
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal.schema import Strategy
from shoal.vehicle import acoustic as ac
from shoal.vehicle import rightofway
from shoal.vehicle.legclock import LegClock, heard_wait, near_legs, only_done
from shoal.vehicle.primitives import Wait

sys.path.insert(0, str(Path(__file__).parent))
from harness import Harness  # noqa: E402
from test_swarm import ALGO, assert_safe, make  # noqa: E402

#: the legs of these cases are plain legs: no right-of-way schedule delays them
PLAIN = Strategy(crossing="give_way")


def beat(committed=True, phase="transit", age=None, n=4):
    return ac.Heartbeat((2, 1), phase, committed, 7, n, (True,) * n, (False,) * n,
                        plan_age=age)


@settings(max_examples=80, deadline=None)
@given(st.floats(0.0, 400.0), st.floats(0.0, 30.0), st.floats(0.0, 5.0),
       st.sampled_from(ac.PHASES), st.integers(1, 40))
def test_the_plan_age_never_puts_the_plan_before_it_was_made(t_plan, queued, flight, phase, n):
    """Encoded at t_plan + queued, heard ``flight`` later: the receiver's bound
    ``now - age`` is never before t_plan, and at most one step (0.5 s) plus the delays after
    it (or the saturation, 127.5 s); the rest of the heartbeat decodes as without the byte."""
    sent = t_plan + queued
    hb = beat(n=n, phase=phase, age=sent - t_plan)
    got = ac.decode(ac.encode_heartbeat(hb))
    now = sent + flight
    bound = now - got.plan_age
    assert bound >= t_plan - 1e-9
    if queued < 255 * ac.PLAN_AGE_RES:
        assert bound <= t_plan + ac.PLAN_AGE_RES + flight + 1e-9
    old = ac.decode(ac.encode_heartbeat(beat(n=n, phase=phase)))
    assert (got.epoch, got.phase, got.have, got.agree) == (old.epoch, old.phase, old.have,
                                                           old.agree)
    assert old.plan_age is None


def test_without_a_plan_age_the_heartbeat_is_the_older_layout_and_a_torn_one_is_dropped():
    old = ac.encode_heartbeat(beat())
    new = ac.encode_heartbeat(beat(age=3.0))
    assert len(new) == len(old) + 1
    want = bytearray(old[:-2])
    want[6] |= ac.FLAG_PLAN_AGE
    assert new[:-2] == bytes(want) + bytes((6,))  # the older body, the flag, 6 steps of 0.5 s
    body = bytearray(old[:-2])
    body[6] |= ac.FLAG_PLAN_AGE  # the flag without its byte
    with pytest.raises(ac.PacketError, match="malformed"):
        ac.decode(bytes(body) + ac._CRC.pack(__import__("zlib").crc32(bytes(body)) & 0xFFFF))
    with pytest.raises(ValueError):
        ac.encode_heartbeat(beat(age=-1.0))


def test_what_the_clock_keeps_does_not_depend_on_the_order_of_hearing():
    heard = [(2, beat(age=4.0), 10.0), (2, beat(age=0.0), 12.0), (3, beat(False, "share"), 5.0),
             (3, beat(age=1.0, phase="adwcc"), 30.0), (4, beat(age=2.5), 20.0)]
    seen = set()
    for order in itertools.permutations(heard):
        c = LegClock()
        for src, hb, t in order:
            c.heard(src, hb, t)
        seen.add((tuple(sorted(c.planned.items())), frozenset(c.done)))
    assert seen == {(((2, 6.0), (3, 29.0), (4, 17.5)), frozenset({3}))}


def test_legs_end_is_the_latest_unfinished_bound():
    c = LegClock()
    c.heard(2, beat(age=0.0), 10.0)
    c.heard(3, beat(age=0.0, phase="arrived"), 11.0)
    assert c.legs_end({2: 5.0, 3: 99.0}, 0.0) == 15.0
    assert c.legs_end({3: 99.0}, 0.0) == -math.inf
    assert c.legs_end({2: 5.0, 4: 30.0}, 0.0) == 30.0  # 4 out of range: from my plan at 0
    c.heard_from(4)
    assert c.legs_end({2: 5.0, 4: 1.0}, 0.0) == math.inf  # 4 in range, not planning yet
    assert not c.single_hop((1, 2, 3, 4, 5), 1) and c.single_hop((1, 2, 3, 4), 1)
    c.begin()
    assert c.legs_end({2: 5.0}, 3.0) == 8.0 and not c.direct


def _drive(proc, t0, clock, events):
    """Run a wait procedure on a sim clock from t0; ``events``: {t: (src, hb)} heard."""
    t, req = t0, next(proc)
    pending = sorted(events.items())
    while True:
        assert isinstance(req, Wait)
        t_next = t + req.seconds
        while pending and pending[0][0] <= t_next:
            te, (src, hb) = pending.pop(0)
            clock.heard(src, hb, te)
        t = t_next
        try:
            req = proc.send(t)
        except StopIteration:
            return t


def test_the_wait_ends_with_the_last_near_leg_or_the_cap():
    clock = LegClock()
    plan = SimpleNamespace(slot={1: (0, 0), 2: (3, 0), 3: (200, 0)},
                           legs={1: (9.0, 0.0), 2: (9.0, 0.0), 3: (90.0, 0.0)})
    sc = SimpleNamespace(vehicle=SimpleNamespace(max_speed=1.0, yaw_rate_deg_s=30.0),
                         camera=SimpleNamespace(range_m=10.0), strategy=PLAIN)
    ctx = SimpleNamespace(me=1, plan=plan, sc=sc, peers=clock)
    need = near_legs(ctx)
    assert set(need) == {2}  # not me, not the far member
    # member 2 (in range) plans at 40 (heard at 47, age 7): the wait ends at 40 + its need
    clock.heard_from(2)
    end = _drive(heard_wait(ctx, 0.0, cap=1e9), 0.0, clock, {47.0: (2, beat(age=7.0))})
    assert end == pytest.approx(40.0 + need[2], abs=1e-6)
    # heard past its leg earlier than the bound: at once (within a poll)
    clock.begin()
    end = _drive(heard_wait(ctx, 0.0, cap=1e9), 0.0, clock,
                 {1.0: (2, beat(age=0.0)), 3.5: (2, beat(age=2.5, phase="adwcc"))})
    assert 3.5 <= end <= 4.5 < 1.0 + need[2]
    # never heard (out of range): the own reading; in range but never planning: the cap
    clock.begin()
    assert _drive(heard_wait(ctx, 0.0, cap=1e9), 0.0, clock, {}) == pytest.approx(need[2])
    clock.heard_from(2)
    assert _drive(heard_wait(ctx, 0.0, cap=33.0), 0.0, clock, {}) == pytest.approx(33.0)


@pytest.mark.parametrize("seed", range(2))
def test_an_early_commit_settles_only_after_the_near_legs_are_over(seed):
    """commit = "complete", settle_wait = "heard" on one lossy shared TDMA medium: no
    vehicle begins its settle loop before every near member planned and then either ended
    its leg or had the whole leg's time; every vehicle arrives, nothing collides."""
    sc, poses = make(6, seed, channel={"collisions": "overlap", "loss": 0.2},
                     strategy={"commit": "complete", "settle_wait": "heard"})
    h = Harness(sc, poses, seed=seed, algo=ALGO)
    planned, ended, looped, need = {}, {}, {}, {}

    def watch(h):
        for v, veh in h.vehicles.items():
            if veh.plan is not None and veh.ctx is not None and v not in planned:
                planned[v] = h.t
                need[v] = near_legs(veh.ctx)
            if veh.phase in ("adwcc", "arrived"):
                ended.setdefault(v, h.t)
            if veh.ctx is not None and veh.ctx.loops > 0:
                looped.setdefault(v, h.t)
        return h.all_in(("arrived",))

    h.run(900, stop=watch, every=0.1)
    assert h.all_in(("arrived",)), h.phases()
    assert_safe(h)
    assert len(looped) == len(h.ids) and len(need) == len(h.ids)  # every one settled
    for i, t_loop in looped.items():
        for j, n_j in need[i].items():
            assert t_loop + 0.2 >= min(ended.get(j, math.inf), planned[j] + n_j), (i, j)


def test_done_ends_the_wait_on_a_quorum_and_loops_count_only_members_past_their_legs():
    """settle_wait = "done": two near members heard past their legs end the wait though a
    third one's bound is far; a loop's sightings keep only members heard past their legs."""
    clock = LegClock()
    plan = SimpleNamespace(slot={1: (0, 0), 2: (3, 0), 3: (0, 3), 4: (-3, 0)},
                           legs={j: (9.0, 0.0) for j in (1, 2, 3, 4)},
                           ord_of={1: 0, 2: 1, 3: 2, 4: 3})
    sc = SimpleNamespace(vehicle=SimpleNamespace(max_speed=1.0, yaw_rate_deg_s=30.0),
                         camera=SimpleNamespace(range_m=10.0), strategy=PLAIN)
    ctx = SimpleNamespace(me=1, plan=plan, sc=sc, peers=clock)
    for j in (2, 3, 4):
        clock.heard_from(j)
    clock.heard(4, beat(age=0.0), 0.0)  # 4 planned at 0, still on its leg
    events = {5.0: (2, beat(age=0.0, phase="adwcc")), 9.0: (3, beat(age=0.0, phase="arrived"))}
    end = _drive(heard_wait(ctx, 0.0, cap=1e9, quorum=2), 0.0, clock, events)
    assert 9.0 <= end <= 10.0
    clock2 = LegClock()
    for j in (2, 3, 4):
        clock2.heard_from(j)
    ctx.peers = clock2  # "heard": 4 in range, never heard planning: the cap
    assert _drive(heard_wait(ctx, 0.0, cap=50.0, quorum=None), 0.0, clock2, events) == 50.0
    seen = {1: (3.0, 0.0), 2: (0.0, 3.0), 3: (-3.0, 0.0)}
    assert only_done(ctx, seen) == {1: (3.0, 0.0), 2: (0.0, 3.0)}  # ords of 2 and 3


def test_a_members_start_delay_of_the_right_of_way_schedule_lengthens_its_wait(monkeypatch):
    """With crossing = "priority" a member that waits (or steps aside) before its leg ends
    it that much later: the heard wait counts it, member by member (and nobody else's)."""
    plan = SimpleNamespace(slot={1: (0, 0), 2: (3, 0), 3: (0, 3)},
                           legs={1: (9.0, 0.0), 2: (9.0, 0.0), 3: (4.0, 0.0)})
    sc = SimpleNamespace(vehicle=SimpleNamespace(max_speed=1.0, yaw_rate_deg_s=30.0),
                         camera=SimpleNamespace(range_m=10.0), strategy=PLAIN)
    ctx = SimpleNamespace(me=1, plan=plan, sc=sc, peers=LegClock())
    plain = near_legs(ctx)
    monkeypatch.setattr(rightofway, "extra_s", lambda ctx: {2: 7.0, 1: 50.0})
    late = near_legs(ctx)
    assert set(late) == set(plain) == {2, 3}
    assert late[2] == pytest.approx(plain[2] + 7.0) and late[3] == plain[3]
