"""Properties of the shared medium (world/medium.py, docs/channel.md "The shared medium"):
half-duplex modems, collisions and capture at the receiver, CSMA at the modem, exact
accounting, and "collisions = none" being the channel from before the medium."""

import hashlib
import math

import numpy as np
import pytest

from shoal.ids import vehicle_ids
from shoal.rng import stream
from shoal.scenario import Channel
from shoal.world.channel import AcousticChannel
from shoal.world.medium import transmission_loss_db

C = 1500.0


def make(n=3, seed=0, **cfg):
    cfg.setdefault("loss", 0.0)
    return AcousticChannel(Channel(**cfg), stream(seed, "channel"), vehicle_ids(n), seed=seed)


def balanced(ch) -> bool:
    a = ch.accounting()
    return a["packets_sent"] == (a["packets_delivered"] + sum(a["packets_dropped"].values())
                                 + a["in_flight"])


def run(ch, pos, sends, until, dt=0.05):
    """Submit ``sends`` [(t, src, dst, nbytes)] at the first step at or after t; poll every
    step; return the deliveries and check the identity at every step."""
    sends = sorted(sends)
    got, k, t = [], 0, 0.0
    for step in range(int(round(until / dt)) + 1):
        t = round(step * dt, 9)
        while k < len(sends) and sends[k][0] <= t + 1e-12:
            _, src, dst, nb = sends[k]
            ch.submit(t, src, dst, bytes(nb), pos)
            k += 1
        got += ch.poll(t, pos)
        assert balanced(ch)
    ch.finish(t)
    assert balanced(ch) and ch.accounting()["in_flight"] == 0
    return got


def fate_of(ch) -> dict[tuple[int, int], str | None]:
    return {(f.pid, f.dst): f.reason for f in ch.fates}


# --------------------------------------------------------------------- two senders
# 1 and 3 are 10 m either side of 2, so their packets reach 2 after the same delay
LINE = {1: (0.0, 0.0), 2: (10.0, 0.0), 3: (20.0, 0.0)}


def test_two_simultaneous_sends_collide_and_one_airtime_apart_do_not():
    ch = make()
    air = ch.airtime(64)
    got = run(ch, LINE, [(0.0, 1, 2, 64), (0.0, 3, 2, 64)], 5.0)
    assert got == [] and ch.accounting()["packets_dropped"] == {"collision": 2}
    ch = make()
    got = run(ch, LINE, [(0.0, 1, 2, 64), (air, 3, 2, 64)], 5.0)
    assert [(d.src, d.dst) for d in got] == [(1, 2), (3, 2)]
    assert ch.accounting()["packets_dropped"] == {}


def test_a_modem_hears_nothing_while_it_sends():
    far = {1: (0.0, 0.0), 2: (90.0, 0.0), 3: (180.0, 0.0)}  # 3 is out of 1's range
    ch = make()
    run(ch, far, [(0.0, 1, 2, 64), (0.5, 2, 3, 16)], 5.0)  # 2 talks while 1's packet arrives
    assert sorted((k[1], r) for k, r in fate_of(ch).items()) == [(2, "half_duplex"), (3, None)]
    ch = make(half_duplex=False)
    run(ch, far, [(0.0, 1, 2, 64), (0.5, 2, 3, 16)], 5.0)
    assert all(r is None for r in fate_of(ch).values())


def test_a_lost_packet_still_interferes():
    ch = make(loss=1.0)
    run(ch, LINE, [(0.0, 1, 2, 64), (0.0, 3, 2, 64)], 5.0)
    assert ch.accounting()["packets_dropped"] == {"loss": 2}
    # one of two lost at random: the other collides with its sound all the same
    for seed in range(20):
        ch = make(seed=seed, loss=0.5)
        run(ch, LINE, [(0.0, 1, 2, 64), (0.0, 3, 2, 64)], 5.0)
        assert ch.accounting()["packets_delivered"] == 0


def test_capture_keeps_the_much_stronger_arrival():
    pos = {1: (0.0, 0.0), 2: (2.0, 0.0), 3: (92.0, 0.0)}
    margin = float(transmission_loss_db(90.0) - transmission_loss_db(2.0))
    assert margin > 6.0
    ch = make(collisions="capture", capture_db=6.0)
    got = run(ch, pos, [(0.0, 1, 2, 64), (0.0, 3, 2, 64)], 5.0)
    assert [d.src for d in got] == [1]
    assert sorted(r for r in fate_of(ch).values() if r) == ["collision"]
    ch = make(collisions="capture", capture_db=margin + 1.0)  # not enough: both lost
    assert run(ch, pos, [(0.0, 1, 2, 64), (0.0, 3, 2, 64)], 5.0) == []
    ch = make(collisions="overlap")
    assert run(ch, pos, [(0.0, 1, 2, 64), (0.0, 3, 2, 64)], 5.0) == []


def test_transmission_loss_grows_with_distance_by_spreading_and_absorption():
    d = np.array([1.0, 10.0, 100.0, 1000.0])
    tl = transmission_loss_db(d)
    assert np.all(np.diff(tl) > 0)
    # 15 dB per decade of spreading plus Thorp absorption (~6 dB/km at 25 kHz)
    assert 15.0 + 5.0 < tl[3] - tl[2] < 15.0 + 7.0


# --------------------------------------------------------------------- the oracle
def oracle(pos, sends, air_of, half_duplex=True):
    """Independent prediction of every packet's fate from the schedule alone: each modem
    sends its queue back to back from the submission; an arrival at r over
    [start + d/c, start + d/c + air) is half-duplex if r's own airtime overlaps it, a
    collision if any other transmission's sound overlaps it there."""
    free, txs = {}, []
    for pid, (t, src, dst, nb) in enumerate(sorted(sends)):
        start = max(t, free.get(src, -1.0))
        free[src] = start + air_of(nb)
        rx = [r for r in pos if r != src] if dst == 0 else [dst]
        txs.append((pid, src, rx, start, air_of(nb)))

    def sound(tx, r):
        d = math.dist(pos[tx[1]], pos[r])
        return (tx[3] + d / C, tx[3] + d / C + tx[4])

    out = {}
    for tx in txs:
        for r in tx[2]:
            s, e = sound(tx, r)
            busy = half_duplex and any(o[1] == r and o[3] < e - 1e-9 and o[3] + o[4] > s + 1e-9
                                       for o in txs)
            hit = any(o is not tx and r != o[1] and sound(o, r)[0] < e - 1e-9
                      and sound(o, r)[1] > s + 1e-9 for o in txs)
            out[(tx[0], r)] = "half_duplex" if busy else "collision" if hit else None
    return out


@pytest.mark.parametrize("seed", range(4))
def test_fates_match_an_interval_overlap_oracle(seed):
    """Random schedules (broadcasts and unicasts, random sizes, random positions in
    range, 30 % loss): every packet not lost has the fate the oracle predicts, and the
    identity holds at every step.  A unicast's sound reaches every vehicle in range, as a
    broadcast's does."""
    g = np.random.default_rng(seed)
    n = 5
    pos = {v: tuple(g.uniform(0.0, 60.0, 2)) for v in range(1, n + 1)}
    sends = [(round(float(g.uniform(0, 40)), 2), int(g.integers(1, n + 1)),
              int(g.choice([0, 0, *range(1, n + 1)])), int(g.integers(8, 65)))
             for _ in range(60)]
    sends = [(t, s, d, nb) for t, s, d, nb in sends if d != s]
    ch = make(n, seed=seed, loss=0.3, queue_limit=1000)
    # the channel starts a transmission at the step of its submission
    sends = [(math.ceil(t / 0.05 - 1e-9) * 0.05, s, d, nb) for t, s, d, nb in sends]
    run(ch, pos, sends, 80.0)
    fates = fate_of(ch)
    want = oracle(pos, sends, ch.airtime)
    assert set(fates) == set(want)
    lost = [k for k, r in fates.items() if r == "loss"]
    assert 0 < len(lost) < len(fates)
    for k, r in fates.items():
        if r != "loss":
            assert r == want[k], (k, r, want[k])
    assert sum(r == "collision" for r in fates.values()) > 0


# --------------------------------------------------------------------- none = before
def _schedule_digest(**extra) -> str:
    cfg = Channel(loss=0.2, duplicate_p=0.1, reorder_p=0.1, queue_limit=4, **extra)
    ids = vehicle_ids(6)
    ch = AcousticChannel(cfg, stream(3, "channel"), ids)
    g = np.random.default_rng(11)
    pos = {v: tuple(g.uniform(0, 150, 2)) for v in ids}
    h = hashlib.sha256()
    t = 0.0
    for step in range(2400):
        t = round(step * 0.05, 9)
        for _ in range(g.poisson(0.3)):
            src, dst = int(g.integers(1, 7)), int(g.integers(0, 7))
            ch.submit(t, src, dst, bytes(g.integers(0, 256, int(g.integers(1, 70)),
                                                    dtype=np.uint8)), pos)
        for d in ch.poll(t, pos):
            h.update(repr((d.pid, d.src, d.dst, d.t_sent, d.t, d.payload)).encode())
    ch.finish(t)
    f = ch.fate_arrays()
    for k in ("pid", "src", "dst", "t", "code"):
        h.update(f[k].tobytes())
    h.update(repr(ch.accounting()).encode())
    return h.hexdigest()


#: _schedule_digest() computed by the channel before the medium existed (commit 8af7eb6)
BEFORE = "d2c815bb58191967f8a50c3c00ba408a9e2b0a4394b4b6b9459381c24e0e14c7"


def test_collisions_none_is_the_channel_before_the_medium_bit_for_bit():
    for extra in ({}, {"half_duplex": False}, {"mac": "csma"}, {"capture_db": 20.0}):
        assert _schedule_digest(collisions="none", **extra) == BEFORE
    assert _schedule_digest(collisions="overlap") != BEFORE


# --------------------------------------------------------------------- CSMA
def test_csma_defers_while_a_carrier_is_at_the_modem_and_misses_what_travels():
    # 3 hears 1's packet arriving (after 20/1500 s) and defers: no collision at 2
    ch = make(mac="csma")
    air = ch.airtime(64)
    got = run(ch, LINE, [(0.0, 1, 2, 64), (0.5, 3, 2, 64)], 6.0)
    assert sorted(d.src for d in got) == [1, 3]
    assert ch.accounting()["csma_deferrals"] == 1
    (late,) = [d for d in got if d.src == 3]
    assert late.t_sent >= air + 20.0 / C
    # at the same instant the sound of the other is still in the water: both go, collide
    ch = make(mac="csma")
    assert run(ch, LINE, [(0.0, 1, 2, 64), (0.0, 3, 2, 64)], 6.0) == []


def test_csma_keeps_a_modem_queue_in_order_and_back_to_back():
    ch = make(mac="csma", queue_limit=100)
    sends = [(0.0, 1, 0, 64)] + [(0.3, 3, 0, int(nb)) for nb in (20, 64, 40)]
    got = run(ch, LINE, sends, 12.0)
    mine = sorted({(d.t_sent, d.pid) for d in got if d.src == 3})
    assert [p for _, p in mine] == sorted(p for _, p in mine)
    for (t0, _), (t1, _) in zip(mine, mine[1:], strict=False):
        assert t1 >= t0 + ch.airtime(20) - 1e-9
