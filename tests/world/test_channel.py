"""Properties of the acoustic channel model (world/channel.py, docs/channel.md)."""

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal.ids import BROADCAST, VehicleId, vehicle_ids
from shoal.rng import stream
from shoal.scenario import Channel
from shoal.world.channel import AcousticChannel


def make(n=5, seed=0, **cfg):
    """A channel of the per-link model (the shared medium off: tests/world/test_medium.py)."""
    cfg.setdefault("collisions", "none")
    return AcousticChannel(Channel(**cfg), stream(seed, "channel"), vehicle_ids(n))


def line(n, spacing=10.0):
    return {VehicleId(i): (spacing * (i - 1), 0.0) for i in range(1, n + 1)}


def balanced(ch: AcousticChannel) -> bool:
    a = ch.accounting()
    return a["packets_sent"] == (a["packets_delivered"] + sum(a["packets_dropped"].values())
                                 + a["in_flight"])


def drain(ch, pos, t_end=1e6):
    return ch.poll(t_end, pos)


def fates_by_link(ch):
    return {(f.pid, f.dst): f for f in ch.fates}


# ---------------------------------------------------------------- accounting and loss
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_10000_packets_under_30pct_loss_exact_accounting(seed):
    n = 11
    ch = make(n, seed, loss=0.3, queue_limit=100_000)
    pos = line(n, 5.0)
    air = ch.airtime(32)
    delivered = []
    for k in range(1000):  # 1000 broadcasts x 10 receivers = 10 000 packets
        now = k * air * 1.5
        ch.submit(now, VehicleId(1 + k % n), BROADCAST, bytes([k % 256]) * 32, pos)
        delivered += ch.poll(now, pos)
        assert balanced(ch)
    delivered += drain(ch, pos)
    a = ch.accounting()
    assert a["packets_sent"] == 10_000 and a["in_flight"] == 0
    assert a["packets_sent"] == a["packets_delivered"] + sum(a["packets_dropped"].values())
    assert set(a["packets_dropped"]) == {"loss"}
    assert a["transmissions"] == 1000 and a["bytes_sent"] == 32_000
    # loss rate within 4.5 sigma of the binomial
    sd = math.sqrt(10_000 * 0.3 * 0.7)
    assert abs(a["packets_dropped"]["loss"] - 3000) < 4.5 * sd
    # fates agree with the counters and with what was handed out: each packet exactly once
    fates = ch.fates
    assert len(fates) == 10_000 and len({(f.pid, f.dst) for f in fates}) == 10_000
    assert Counter(f.reason for f in fates if not f.delivered) == a["packets_dropped"]
    assert {(d.pid, d.dst) for d in delivered} == {(f.pid, f.dst) for f in fates if f.delivered}
    assert all(d.t == fates_by_link(ch)[(d.pid, d.dst)].t for d in delivered[:50])


def test_loss_grows_with_distance():
    ch = make(3, 4, loss=0.1, loss_per_100m=0.4, range_m=1000.0, queue_limit=100_000)
    pos = {VehicleId(1): (0.0, 0.0), VehicleId(2): (10.0, 0.0), VehicleId(3): (100.0, 0.0)}
    for k in range(4000):
        ch.submit(k * 2.0, VehicleId(1), BROADCAST, b"x" * 8, pos)
    drain(ch, pos)
    lost = Counter(f.dst for f in ch.fates if f.reason == "loss")
    # expected p: 0.1 + 0.04 = 0.14 at 10 m, 0.1 + 0.4 = 0.5 at 100 m
    for dst, p in ((2, 0.14), (3, 0.5)):
        assert abs(lost[dst] - 4000 * p) < 4.5 * math.sqrt(4000 * p * (1 - p))


# ---------------------------------------------------------------- bitrate, delay, range
def test_throughput_per_sender_never_exceeds_bitrate():
    rng = np.random.default_rng(7)
    ch = make(3, 5, loss=0.0, bitrate_bps=500.0, queue_limit=10_000)
    pos = line(3)
    sizes = {}
    # offered load ~4x the bitrate: 64-byte packets every ~0.25 s from vehicle 1
    t = 0.0
    out = []
    for _ in range(400):
        t += rng.exponential(0.25)
        n = int(rng.integers(1, 65))
        pid = ch.submit(t, VehicleId(1), VehicleId(2), bytes(n), pos)
        sizes[pid] = n
        out += ch.poll(t, pos)
    out += drain(ch, pos)
    starts = sorted({(d.t_sent, d.pid) for d in out})
    assert len(starts) == 400
    t0 = np.array([s for s, _ in starts])
    air = np.array([8 * sizes[p] / 500.0 for _, p in starts])
    # transmission k starts only when k-1's airtime is over (and in submission order)
    assert np.all(t0[1:] >= t0[:-1] + air[:-1] - 1e-9)
    assert [p for _, p in starts] == sorted(sizes)
    # bits sent over any prefix never exceed bitrate x elapsed air time
    cum_bits = np.cumsum(air) * 500.0
    assert np.all(cum_bits <= 500.0 * (t0 + air - t0[0]) + 1e-6)
    assert cum_bits[-1] / (t0[-1] + air[-1] - t0[0]) <= 500.0 + 1e-9


def test_delay_is_distance_over_sound_speed_plus_airtime():
    rng = np.random.default_rng(3)
    n = 8
    ch = make(n, 6, loss=0.0, range_m=500.0)
    pos = {VehicleId(i): tuple(rng.uniform(-200, 200, 2)) for i in range(1, n + 1)}
    out, t_sub = [], {}
    for k, src in enumerate(range(1, n + 1)):
        now = 10.0 * k
        pid = ch.submit(now, VehicleId(src), BROADCAST, bytes(40), pos)
        t_sub[pid] = now
        out += ch.poll(now, pos)
    out += drain(ch, pos)
    assert len(out) == n * (n - 1)
    for d in out:
        dist = math.dist(pos[d.src], pos[d.dst])
        assert d.t_sent == t_sub[d.pid]  # idle modem: on the air at once
        assert d.t - d.t_sent == pytest.approx(dist / 1500.0 + 8 * 40 / 500.0, abs=1e-12)


def test_beyond_range_is_dropped_as_range():
    ch = make(3, 0, loss=0.0, range_m=50.0)
    pos = {VehicleId(1): (0.0, 0.0), VehicleId(2): (50.0, 0.0), VehicleId(3): (0.0, -50.001)}
    ch.submit(0.0, VehicleId(1), BROADCAST, b"hello", pos)
    out = drain(ch, pos)
    assert [d.dst for d in out] == [2]
    assert ch.accounting()["packets_dropped"] == {"range": 1}
    assert fates_by_link(ch)[(0, 3)].reason == "range"


def test_fate_uses_positions_at_transmission_start():
    ch = make(2, 0, loss=0.0, range_m=100.0, bitrate_bps=80.0)  # 10 bytes = 1 s of air
    near = {VehicleId(1): (0.0, 0.0), VehicleId(2): (30.0, 0.0)}
    far = {VehicleId(1): (0.0, 0.0), VehicleId(2): (300.0, 0.0)}
    ch.submit(0.0, VehicleId(1), VehicleId(2), bytes(10), near)   # on the air at 0
    ch.submit(0.0, VehicleId(1), VehicleId(2), bytes(10), near)   # queued: starts at 1.0
    ch.poll(1.0, far)  # at its start the receiver is out of range
    drain(ch, far)
    assert [f.reason for f in ch.fates] == ["range", None]


# ---------------------------------------------------------------- partitions
def cut_oracle(groups, one_way, s, d, n):
    g = {v: i for i, grp in enumerate(groups) for v in grp}
    gs, gd = g.get(s, len(groups)), g.get(d, len(groups))
    return gs < gd if one_way else gs != gd


@pytest.mark.parametrize("one_way", [False, True])
def test_partition_blocks_exactly_the_cut_links_and_heals(one_way):
    n = 6
    groups = [[1, 2], [3, 4]]  # 5 and 6 form the implicit last group
    ch = make(n, 9, loss=0.0)
    pos = line(n, 5.0)
    ch.set_partition(groups, one_way, until=100.0)
    for src in range(1, n + 1):
        ch.submit(float(src), VehicleId(src), BROADCAST, b"p", pos)
    drain_t = 50.0
    got = {(d.src, d.dst) for d in ch.poll(drain_t, pos)}
    want = {(s, d) for s in range(1, n + 1) for d in range(1, n + 1)
            if s != d and not cut_oracle(groups, one_way, s, d, n)}
    assert got == want
    assert ch.accounting()["packets_dropped"] == {"partition": n * (n - 1) - len(want)}
    # a transmission queued before `until` but starting after it is not cut
    ch2 = make(2, 9, loss=0.0, bitrate_bps=8.0)  # 1 byte = 1 s of air
    p2 = line(2)
    ch2.set_partition([[1], [2]], one_way, until=1.0)
    ch2.submit(0.0, VehicleId(1), VehicleId(2), b"a", p2)  # starts 0.0: cut
    ch2.submit(0.0, VehicleId(1), VehicleId(2), b"b", p2)  # starts 1.0: healed
    out = drain(ch2, p2)
    assert [d.payload for d in out] == [b"b"]
    # after `until` everything flows again
    before = ch.accounting()["packets_delivered"]
    for src in range(1, n + 1):
        ch.submit(100.0 + src, VehicleId(src), BROADCAST, b"q", pos)
    drain(ch, pos)
    assert ch.accounting()["packets_delivered"] - before == n * (n - 1)
    assert balanced(ch) and ch.accounting()["in_flight"] == 0


def test_clear_partition_and_bad_groups():
    ch = make(3, 0, loss=0.0)
    pos = line(3)
    ch.set_partition([[1], [2, 3]], False, until=1e9)
    ch.clear_partition()
    ch.submit(0.0, VehicleId(1), BROADCAST, b"z", pos)
    assert len(drain(ch, pos)) == 2
    with pytest.raises(ValueError):
        ch.set_partition([[1], [1, 2]], False, 5.0)
    with pytest.raises(ValueError):
        ch.set_partition([[9]], False, 5.0)


# ---------------------------------------------------------------- drops at the modem
def test_oversize_and_queue_full_are_dropped_and_counted():
    ch = make(5, 0, loss=0.0, max_packet_bytes=64, queue_limit=3)
    pos = line(5)
    ch.submit(0.0, VehicleId(1), BROADCAST, bytes(65), pos)
    a = ch.accounting()
    assert a["packets_dropped"] == {"oversize": 4} and a["transmissions"] == 0
    assert a["bytes_sent"] == 0
    for _ in range(10):  # 1 on the air + 3 waiting; 6 refused, 4 packets each
        ch.submit(0.0, VehicleId(2), BROADCAST, bytes(64), pos)
    assert ch.queued(VehicleId(2)) == 3
    a = ch.accounting()
    assert a["packets_dropped"] == {"oversize": 4, "queue_full": 24}
    assert a["transmissions"] == 4 and a["bytes_sent"] == 4 * 64
    # once the first airtime is over, one slot frees up
    air = ch.airtime(64)
    ch.submit(air, VehicleId(2), VehicleId(3), bytes(8), pos)
    assert ch.accounting()["packets_dropped"]["queue_full"] == 24
    drain(ch, pos)
    a = ch.accounting()
    assert a["packets_delivered"] == 4 * 4 + 1 and balanced(ch)


def test_bad_addressing_and_rejects_never_raise():
    ch = make(3, 0, loss=0.0)
    pos = line(3)
    ch.submit(0.0, VehicleId(1), VehicleId(1), b"me", pos)      # to itself
    ch.submit(0.0, VehicleId(1), VehicleId(7), b"who", pos)     # no such vehicle
    ch.submit(0.0, VehicleId(99), BROADCAST, b"ghost", pos)     # no such sender
    ch.submit(0.0, VehicleId(2), VehicleId(3), b"ok", {VehicleId(2): (0.0, 0.0)})  # 3 absent
    ch.reject(0.0, VehicleId(2), "malformed")
    ch.reject(0.0, VehicleId(10**30), "spoofed")
    drain(ch, pos)
    a = ch.accounting()
    assert a["packets_dropped"] == {"invalid": 3, "absent": 1, "malformed": 1, "spoofed": 1}
    assert a["packets_sent"] == 6 and balanced(ch)
    assert a["transmissions"] == 1


def test_time_must_not_go_backwards():
    ch = make(2)
    ch.poll(5.0, line(2))
    with pytest.raises(ValueError):
        ch.poll(4.0, line(2))


# ---------------------------------------------------------------- duplicates, reorder, bursts
def test_duplicates_are_extra_copies_not_deliveries():
    ch = make(4, 2, loss=0.0, duplicate_p=1.0, reorder_delay_s=0.5)
    pos = line(4)
    ch.submit(0.0, VehicleId(1), BROADCAST, b"d", pos)
    out = drain(ch, pos)
    a = ch.accounting()
    assert len(out) == 6 and a["packets_delivered"] == 3 and a["duplicates"] == 3
    assert Counter((d.pid, d.dst) for d in out) == {(0, 2): 2, (0, 3): 2, (0, 4): 2}
    assert balanced(ch)


def test_reordering_adds_bounded_extra_delay_and_reorders():
    ch = make(2, 3, loss=0.0, reorder_p=0.5, reorder_delay_s=2.0, queue_limit=1000)
    pos = line(2)
    for k in range(200):
        ch.submit(0.0, VehicleId(1), VehicleId(2), bytes([k]), pos)
    out = drain(ch, pos)
    base = 10.0 / 1500.0 + 8 / 500.0
    extra = np.array([d.t - d.t_sent - base for d in out])
    assert extra.min() >= -1e-9 and extra.max() <= 2.0 + 1e-9
    assert 50 < np.sum(extra > 1e-9) < 150
    assert [d.payload[0] for d in out] != list(range(200))  # some overtaking happened
    assert [d.t for d in out] == sorted(d.t for d in out)  # poll is in arrival order


def test_bursts_apply_until_their_end():
    ch = make(2, 1, loss=0.0)
    pos = line(2)
    ch.set_burst("loss", 1.0, until=10.0)
    ch.set_burst("delay", 3.0, until=10.0)
    ch.submit(0.0, VehicleId(1), VehicleId(2), b"a", pos)
    ch.submit(9.9, VehicleId(2), VehicleId(1), b"b", pos)
    assert drain(ch, pos, 10.0) == []
    ch.set_burst("loss", 0.0, until=100.0)
    ch.submit(20.0, VehicleId(1), VehicleId(2), b"c", pos)  # delay burst over
    ch.set_burst("delay", 3.0, until=40.0)
    ch.submit(30.0, VehicleId(1), VehicleId(2), b"d", pos)  # delay burst on
    c, d = drain(ch, pos)
    assert (c.t - c.t_sent) == pytest.approx(10 / 1500 + 8 / 500, abs=1e-12)
    assert (d.t - d.t_sent) == pytest.approx(3.0 + 10 / 1500 + 8 / 500, abs=1e-12)
    assert ch.accounting()["packets_dropped"] == {"loss": 2}
    with pytest.raises(ValueError):
        ch.set_burst("jam", 1.0, 5.0)


def test_finish_drops_what_is_still_in_the_water():
    ch = make(3, 0, loss=0.0, bitrate_bps=8.0)  # 1 byte = 1 s
    pos = line(3)
    for _ in range(3):
        ch.submit(0.0, VehicleId(1), BROADCAST, b"x", pos)
    out = ch.poll(1.5, pos)
    assert len(out) == 2 and ch.accounting()["in_flight"] == 4
    ch.finish(1.5)
    a = ch.accounting()
    assert a["in_flight"] == 0 and a["packets_dropped"] == {"in_flight": 4}
    assert a["packets_sent"] == a["packets_delivered"] + 4


# ---------------------------------------------------------------- determinism
def run_script(seed, **cfg):
    ch = make(6, seed, **cfg)
    rng = np.random.default_rng(11)
    pos = {VehicleId(i): tuple(rng.uniform(-60, 60, 2)) for i in range(1, 7)}
    out = []
    for k in range(300):
        now = 0.37 * k
        dst = int(rng.integers(0, 7))
        ch.submit(now, VehicleId(int(rng.integers(1, 7))), VehicleId(dst), bytes(20), pos)
        out += ch.poll(now, pos)
    out += drain(ch, pos)
    return ch.fates, out


def test_same_seed_same_fates():
    cfg = dict(loss=0.3, loss_per_100m=0.2, range_m=120.0, duplicate_p=0.1, reorder_p=0.2)
    f1, o1 = run_script(5, **cfg)
    f2, o2 = run_script(5, **cfg)
    f3, _ = run_script(6, **cfg)
    assert f1 == f2 and o1 == o2
    assert f1 != f3


ops = st.lists(st.tuples(st.floats(0.0, 3.0), st.integers(0, 5), st.integers(-1, 5),
                         st.integers(0, 80)), max_size=60)


@settings(max_examples=60, deadline=None)
@given(ops, st.integers(0, 3))
def test_accounting_balances_after_any_sequence(seq, seed):
    ch = make(4, seed, loss=0.3, range_m=25.0, duplicate_p=0.2, reorder_p=0.3,
              queue_limit=2, max_packet_bytes=64)
    pos = line(4, 9.0)
    now, handed = 0.0, 0
    for dt, src, dst, size in seq:
        now += dt
        if dst < 0:
            ch.reject(now, VehicleId(src), "malformed")
        else:
            ch.submit(now, VehicleId(src), VehicleId(dst), bytes(size), pos)
        handed += len(ch.poll(now, pos))
        assert balanced(ch)
    ch.finish(now)
    a = ch.accounting()
    assert a["in_flight"] == 0
    assert a["packets_sent"] == a["packets_delivered"] + sum(a["packets_dropped"].values())
    assert handed == a["packets_delivered"] + a["duplicates"]
    assert len(ch.fates) == a["packets_sent"]
