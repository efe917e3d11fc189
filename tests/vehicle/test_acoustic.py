"""The packet codec: round trips, size limits, and that no payload ever escapes as anything
but a PacketError."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal.vehicle import acoustic as ac

ids = st.integers(1, 200)
coord = st.floats(-300.0, 300.0, allow_nan=False)
entries = st.lists(st.tuples(ids, coord, coord), max_size=40)
epochs = st.tuples(st.integers(0, 65535), st.integers(0, 65535))


@settings(max_examples=200, deadline=None)
@given(epochs, ids, entries, st.integers(24, 256))
def test_table_round_trip_within_packet_size(epoch, origin, ents, max_bytes):
    frags = ac.encode_table(epoch, origin, ents, max_bytes)
    assert all(len(f) <= max_bytes for f in frags)
    dec = [ac.decode(f) for f in frags]
    assert {d.index for d in dec} == set(range(len(frags)))
    assert all(d.origin == origin and d.epoch == epoch and d.count == len(ents) for d in dec)
    got = [e for d in sorted(dec, key=lambda d: d.index) for e in d.entries]
    assert [j for j, _, _ in got] == [j for j, _, _ in ents]
    # int16 centimetres: within half a centimetre
    err = np.abs(np.array([(x, y) for _, x, y in got]).reshape(-1, 2)
                 - np.array([(x, y) for _, x, y in ents]).reshape(-1, 2))
    assert (err <= 0.005 + 1e-9).all()
    assert len({d.version for d in dec}) == 1


@settings(max_examples=100, deadline=None)
@given(epochs, st.sets(ids, min_size=1, max_size=60), st.data())
def test_heartbeat_and_epoch_round_trip(epoch, roster, data):
    n = len(roster)
    bm = st.lists(st.booleans(), min_size=n, max_size=n)
    width = data.draw(st.sampled_from(ac.AGE_BITS))
    ages = tuple(data.draw(st.lists(st.integers(0, 2**width - 1), min_size=n, max_size=n))) \
        if width else ()
    hb = ac.Heartbeat(epoch, data.draw(st.sampled_from(ac.PHASES)), data.draw(st.booleans()),
                      data.draw(st.integers(0, 2**32 - 1)), n, tuple(data.draw(bm)),
                      tuple(data.draw(bm)), ages, width)
    enc = ac.encode_heartbeat(hb)
    assert len(enc) == ac.hb_size(n, width)
    assert ac.decode(enc) == hb
    coord_id = min(roster)
    a = ac.decode(ac.encode_epoch((epoch[0], coord_id), roster))
    assert a == ac.EpochAnnounce((epoch[0], coord_id), tuple(sorted(roster)))


def test_join_round_trip():
    j = ac.Join((3, 2), 7, ac.JOIN_CONFLICT, 2, 0xBEEF)
    assert ac.decode(ac.encode_join(j)) == j


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=80))
def test_random_bytes_only_raise_packet_error(data):
    try:
        ac.decode(data)
    except ac.PacketError as e:
        assert e.reason in ("short", "crc", "version", "kind", "malformed")


@pytest.mark.parametrize("payload", [
    ac.encode_table((1, 1), 3, [(j, 0.37 * j, -1.1 * j) for j in range(1, 9)], 64)[0],
    ac.encode_heartbeat(ac.Heartbeat((2, 1), "share", True, 0xDEADBEEF, 10, (True,) * 10,
                                     (False,) * 10, tuple(range(10)), 4)),
    ac.encode_epoch((4, 2), [2, 3, 5, 8, 13]),
    ac.encode_join(ac.Join((1, 1), 4, ac.JOIN_IN, 0, 77)),
])
def test_every_single_bit_flip_is_detected(payload):
    for k in range(8 * len(payload)):
        bad = bytearray(payload)
        bad[k >> 3] ^= 1 << (k & 7)
        with pytest.raises(ac.PacketError):
            ac.decode(bytes(bad))


def test_capacity_limits_are_clear_errors():
    with pytest.raises(ValueError, match="max_packet_bytes"):
        ac.check_capacity(16, 6)
    with pytest.raises(ValueError, match="heartbeat"):
        ac.check_capacity(64, 200)
    ac.check_capacity(64, 55)


def test_default_channel_fits_eight_entries_per_fragment():
    assert ac.entries_per_fragment(64) == 8
    assert ac.best_age_bits(55, 64) == 4 and ac.hb_size(55, 4) <= 64
    widths = [ac.best_age_bits(n, 64) for n in range(1, 200)]
    assert widths == sorted(widths, reverse=True)  # finer ages for smaller swarms
    for n, w in zip(range(1, 200), widths, strict=True):
        assert (w > 0) == (ac.hb_size(n, 1) <= 64)
        if w:
            assert ac.hb_size(n, w) <= 64
            ac.check_capacity(64, n)
        else:
            with pytest.raises(ValueError):
                ac.check_capacity(64, n)
