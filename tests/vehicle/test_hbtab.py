"""The third round of #16 on the shared TDMA medium: a heartbeat and a table fragment in one
packet (``strategy.hb_tab``) and heartbeats built when sent (``strategy.hb_content``);
docs/protocol.md "HBTAB", docs/performance.md "Third round: sharing"."""

import struct
import sys
import zlib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal.vehicle import acoustic as ac
from shoal.vehicle import hbtab, pace
from shoal.vehicle.mac import Tdma, make_mac, slot_s
from shoal.vehicle.radio import DATA, TxQueue

sys.path.insert(0, str(Path(__file__).parent))
from harness import Harness  # noqa: E402
from test_pace import drain  # noqa: E402
from test_swarm import ALGO, assert_safe, make, planned_same_epoch  # noqa: E402

BITRATE = 500.0
SHARED = {"collisions": "overlap", "loss": 0.2}


def beat(epoch, n, bits, plan_age, draw) -> ac.Heartbeat:
    return ac.Heartbeat(epoch, draw(st.sampled_from(ac.PHASES)), draw(st.booleans()),
                        draw(st.integers(0, 2**32 - 1)), n,
                        tuple(draw(st.lists(st.booleans(), min_size=n, max_size=n))),
                        tuple(draw(st.lists(st.booleans(), min_size=n, max_size=n))),
                        tuple(draw(st.lists(st.integers(0, 2**bits - 1), min_size=n,
                                            max_size=n))) if bits else (),
                        bits, plan_age=plan_age)


@st.composite
def pairs(draw):
    epoch = (draw(st.integers(0, 0xFFFF)), draw(st.integers(0, 0xFFFF)))
    n = draw(st.integers(1, 24))
    bits = draw(st.sampled_from(ac.AGE_BITS))
    age = draw(st.one_of(st.none(), st.sampled_from([0.0, 3.5, 127.5])))
    h = beat(epoch, n, bits, age, draw)
    ents = draw(st.lists(st.tuples(st.integers(0, 0xFFFF), st.integers(-30000, 30000),
                                   st.integers(-30000, 30000)), max_size=12))
    origin = draw(st.integers(1, 0xFFFF))
    frag = ac.encode_table(epoch, origin, [(j, x / 100, y / 100) for j, x, y in ents],
                           200)[0]
    return ac.encode_heartbeat(h), frag


def seal(body: bytes) -> bytes:
    return body + struct.pack("<H", zlib.crc32(body) & 0xFFFF)


@settings(max_examples=150, deadline=None)
@given(pairs())
def test_an_hbtab_decodes_to_exactly_its_two_packets(pair):
    hb, frag = pair
    both = hbtab.combine(hb, frag)
    assert len(both) == len(hb) + len(frag) - hbtab.HBTAB_SAVING
    got = hbtab.decode(both)
    assert isinstance(got, hbtab.HbTab) and ac.kind_of(both) == "hbtab"
    assert got.hb == ac.decode(hb) and got.frag == ac.decode(frag)


@settings(max_examples=100, deadline=None)
@given(pairs(), st.data())
def test_a_cut_or_padded_hbtab_is_dropped_as_malformed(pair, data):
    """Strict decoder: an HBTAB cut inside its heartbeat, its fragment header or an entry,
    or with a stray byte, fails (re-sealed, so the CRC holds and only the layout is wrong);
    cut between entries it is a shorter fragment (as a TAB cut there would be)."""
    hb, frag = pair
    body = hbtab.combine(hb, frag)[:-2]
    cut = data.draw(st.integers(1, len(body) - 1))
    head = len(hb) - 2 + 8  # the heartbeat's body and the fragment's header
    if cut < head or (cut - head) % 6:
        with pytest.raises(ac.PacketError, match="malformed"):
            hbtab.decode(seal(body[:cut]))
    else:
        assert len(hbtab.decode(seal(body[:cut])).frag.entries) == (cut - head) // 6
    with pytest.raises(ac.PacketError, match="malformed"):
        hbtab.decode(seal(body + b"\x00"))


def test_combine_takes_only_a_heartbeat_and_a_fragment_of_one_epoch():
    h = ac.encode_heartbeat(ac.Heartbeat((3, 1), "share", False, 7, 4, (True,) * 4,
                                         (False,) * 4))
    f = ac.encode_table((3, 1), 2, [(1, 0.5, 0.5)], 64)[0]
    other = ac.encode_table((3, 2), 2, [(1, 0.5, 0.5)], 64)[0]
    hbtab.combine(h, f)
    for a, b in ((h, other), (f, h), (h, h), (f, f)):
        with pytest.raises(ValueError):
            hbtab.combine(a, b)


@pytest.mark.parametrize("n", [2, 6, 10, 21, 30])
def test_tables_are_cut_into_the_fewest_fragments_as_even_as_can_be(n):
    """Under hb_tab = "one" a table is as many fragments as with the packets apart (the
    fewest), each but the last of the even share of the entries, and each fits an HBTAB beside an
    age-less heartbeat whenever the even cut is small enough."""
    sc, _ = make(n, 0, channel={"collisions": "overlap"}, strategy={"hb_tab": "one"})
    apart, _ = make(n, 0, channel={"collisions": "overlap"}, strategy={"hb_tab": "apart"})
    mac, top = make_mac(1, sc), sc.channel.max_packet_bytes
    room = hbtab.tab_bytes_beside_hb(top, n)
    for k in range(0, 3 * n):
        ents = [(j, 0.1 * j, -0.1 * j) for j in range(1, k + 1)]
        cut = ac.encode_table((1, 1), 1, ents, pace.frag_bytes(sc, mac, n, k))
        plain = ac.encode_table((1, 1), 1, ents, pace.frag_bytes(apart, mac, n, k))
        assert len(cut) == len(plain) and all(len(f) <= top for f in cut)
        even = -(-max(k, 1) // len(cut))  # entries of each fragment but the last
        assert all(len(f) == 15 + even * hbtab.ENTRY_BYTES for f in cut[:-1])
        if even * hbtab.ENTRY_BYTES + 15 <= room:
            assert all(ac.hb_size(n, 0) + len(f) - hbtab.HBTAB_SAVING <= top for f in cut)
    assert pace.frag_bytes(apart, mac, n, 9) == top
    assert pace.pair_bytes(apart, mac) == 0 and pace.pair_bytes(sc, mac) > 0
    plain_sc, _ = make(n, 0)  # no shared medium, no TDMA: no pairing
    assert pace.pair_bytes(plain_sc, make_mac(1, plain_sc)) == 0


def tdma(index=1, n=6):
    sc, _ = make(n, 0, channel={"collisions": "overlap"})
    return Tdma(index, n, slot_s(sc), 100.0 / 1500.0), sc


def heartbeat(n: int, bits: int, have: int) -> bytes:
    return ac.encode_heartbeat(ac.Heartbeat(
        (1, 1), "share", False, 9, n, tuple(k < have for k in range(n)), (False,) * n,
        (0,) * n if bits else (), bits))


def test_a_slot_carries_the_heartbeat_and_the_next_fragment_in_one_packet():
    mac, _ = tdma(0)
    q = TxQueue(BITRATE, mac, fill=True, pair_max=64)
    q.put(heartbeat(10, 4, 1), DATA, "hb",  # 24 bytes with its age buckets, 19 without
          build=lambda lim: heartbeat(10, 4 if lim >= 24 else 0, 1))
    frags = ac.encode_table((1, 1), 1, [(j, 0.1 * j, 0.0) for j in range(2, 13)],
                            hbtab.tab_bytes_beside_hb(64, 10))
    for k, f in enumerate(frags):
        q.put(f, DATA, ("tab", 1, k))
    sent = drain(q, 10 * mac.frame)
    kinds = [ac.kind_of(p) for _, p in sent]
    assert kinds[0] == "hbtab" and kinds.count("hbtab") == 1  # one heartbeat queued
    got = hbtab.decode(sent[0][1])
    assert got.frag == ac.decode(frags[0]) and got.hb.age_bits == 0  # shrunk to fit
    assert sorted(p for _, p in sent[1:]) == sorted(frags[1:])
    assert all(len(p) <= 64 for _, p in sent) and q.paired == 1
    off = TxQueue(BITRATE, mac, fill=True)  # pairing off: the same packets, apart
    off.put(heartbeat(10, 4, 1), DATA, "hb")
    for k, f in enumerate(frags):
        off.put(f, DATA, ("tab", 1, k))
    assert [ac.kind_of(p) for _, p in drain(off, 10 * mac.frame)].count("hbtab") == 0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(1, 8), min_size=1, max_size=8), st.integers(0, 5),
       st.integers(0, 3))
def test_paired_packets_end_inside_the_slot_and_nothing_is_lost(nents, index, at):
    """Heartbeats (rebuilt at send) and fragments of any size: every release lies in the
    own slot and ends there, every fragment goes exactly once (alone or paired)."""
    mac, _ = tdma(index)
    q = TxQueue(BITRATE, mac, fill=True, pair_max=64)
    frags = [ac.encode_table((1, 1), 1 + k, [(j, 0.1, 0.2) for j in range(2, 2 + e)], 64)[0]
             for k, e in enumerate(nents)]
    for k, f in enumerate(frags):
        if k == at:
            q.put(heartbeat(6, 4, k), DATA, "hb", build=lambda lim: heartbeat(6, 0, 6))
        q.put(f, DATA, ("tab", 1 + k, 0))
    sent = drain(q, 40 * mac.frame)
    out = []
    for t, p in sent:
        pkt = hbtab.decode(p)
        out += [pkt.frag] if isinstance(pkt, hbtab.HbTab) else [pkt] if isinstance(
            pkt, ac.TabFragment) else []
        start = ((t - index * mac.slot) // mac.frame) * mac.frame + index * mac.slot
        air = 8 * len(p) / BITRATE
        assert start - 1e-9 <= t and len(p) <= 64
        assert t + air + min(mac.prop, mac.slot - air) <= start + mac.slot + 1e-9
    assert sorted(out, key=lambda f: f.origin) == [ac.decode(f) for f in frags]


def run(seed: int, n: int = 6, **strategy):
    sc, poses = make(n, seed, channel=SHARED, strategy=strategy)
    h = Harness(sc, poses, seed=seed, algo=ALGO, dt=sc.world.dt)
    h.run(900, stop=planned_same_epoch, every=0.5)
    return h


@pytest.mark.parametrize("seed", range(3))
def test_one_packet_plans_the_same_set_as_two(seed):
    """hb_tab = "one" on one TDMA medium with 20 % loss: everyone plans one epoch's one set,
    the same set (digest, order, slots) as with the packets apart, and HBTABs were heard."""
    one, apart = run(seed, hb_tab="one"), run(seed, hb_tab="apart")
    for h in (one, apart):
        assert planned_same_epoch(h), h.phases()
        assert_safe(h)
    p1, p2 = one.vehicles[1].plan, apart.vehicles[1].plan
    assert p1.digest == p2.digest and dict(p1.slot) == dict(p2.slot)
    assert sum(v.counters["rx_hbtab"] for v in one.vehicles.values()) > 0
    assert sum(v.counters["rx_hbtab"] for v in apart.vehicles.values()) == 0


def test_a_heartbeat_says_the_state_when_it_goes_out():
    """hb_content = "sent": the queued heartbeat is rebuilt at its release (a table that came
    while it waited for the slot shows in it); "queued": it says the state when queued."""
    for content, fresh in (("sent", True), ("queued", False)):
        h = run(0, hb_content=content, hb_tab="apart")
        v = h.vehicles[2]
        q = v.p.txq
        q.clear()
        v.beats._fire("hb")
        before = ac.decode(q._keyed["hb"].payload).have_mask
        v.sharing.held_mask = v.sharing.full_mask ^ 1 if before == v.sharing.full_mask \
            else v.sharing.full_mask
        want = v.sharing.held_mask
        out, t = [], h.t
        while len(q) and t < h.t + 3 * q.mac.frame:
            out += q.pop_due(t)
            t = round(t + 0.05, 9)
        out = [(None, p) for p, _ in out]
        hb = next(ac.decode(p) for _, p in out if ac.kind_of(p) == "hb")
        assert (hb.have_mask == want) is fresh and (hb.have_mask == before) is not fresh
