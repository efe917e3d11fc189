"""The vectorised bit codecs (numpy packbits/unpackbits) equal the simple per-bit reference
they replaced, byte for byte, on random inputs; and the packets built from them keep their
layout."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal.vehicle import acoustic as ac


def ref_bits(flags):
    out = bytearray((len(flags) + 7) // 8)
    for k, f in enumerate(flags):
        if f:
            out[k >> 3] |= 1 << (k & 7)
    return bytes(out)


def ref_unbits(data, n):
    return tuple(bool(data[k >> 3] >> (k & 7) & 1) for k in range(n))


def ref_pack(values, width):
    out = bytearray((len(values) * width + 7) // 8)
    for k, v in enumerate(values):
        pos = k * width
        out[pos >> 3] |= (int(v) & ((1 << width) - 1)) << (pos & 7)
    return bytes(out)


def ref_unpack(data, n, width):
    mask = (1 << width) - 1
    return tuple(data[(k * width) >> 3] >> ((k * width) & 7) & mask for k in range(n))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.booleans(), max_size=1100))
def test_bits_equal_the_reference_and_invert(flags):
    enc = ac.bits(flags)
    assert enc == ref_bits(flags)
    got = ac.unbits(enc, len(flags))
    assert got == ref_unbits(enc, len(flags)) == tuple(flags)
    assert all(type(f) is bool for f in got)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=140), st.data())
def test_unbits_of_any_bytes_equals_the_reference(data, d):
    n = d.draw(st.integers(0, 8 * len(data)))
    assert ac.unbits(data, n) == ref_unbits(data, n)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from((1, 2, 4)), st.data())
def test_pack_equals_the_reference_and_unpack_inverts(width, d):
    vals = d.draw(st.lists(st.integers(-40, 40), max_size=1100))  # out of range: masked
    enc = ac.pack(vals, width)
    assert enc == ref_pack(vals, width)
    masked = tuple(v & ((1 << width) - 1) for v in vals)
    got = ac.unpack(enc, len(vals), width)
    assert got == masked == ref_unpack(enc, len(vals), width)
    assert all(type(v) is int for v in got)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=140), st.sampled_from((1, 2, 4)), st.data())
def test_unpack_of_any_bytes_equals_the_reference(data, width, d):
    n = d.draw(st.integers(0, 8 * len(data) // width))
    assert ac.unpack(data, n, width) == ref_unpack(data, n, width)


@settings(max_examples=100, deadline=None)
@given(st.sets(st.integers(1, 2000), min_size=1, max_size=300))
def test_epoch_roster_bitmap_is_the_reference_layout(roster):
    enc = ac.encode_epoch((1, min(roster)), roster)
    flags = [False] * max(roster)
    for v in roster:
        flags[v - 1] = True
    body = enc[:-2]
    assert body[6:] == ref_bits(flags) and body[5] == len(ref_bits(flags))
    assert ac.decode(enc).roster == tuple(sorted(roster))


def test_short_data_is_an_index_error_as_before():
    for call in (lambda: ac.unbits(b"\x01", 9), lambda: ac.unpack(b"\x01", 3, 4)):
        try:
            call()
        except IndexError:
            continue
        raise AssertionError("no IndexError")
    assert ac.unpack(b"", 0, 2) == () and ac.bits([]) == b"" and ac.pack([], 4) == b""
    rng = np.random.default_rng(1)  # a big heartbeat round trip (1000-vehicle roster)
    n = 1000
    hb = ac.Heartbeat((3, 1), "share", True, 7, n, tuple(rng.random(n) < 0.5),
                      tuple(rng.random(n) < 0.5), tuple(rng.integers(0, 4, n).tolist()), 2)
    hb = ac.Heartbeat(hb.epoch, hb.phase, hb.committed, hb.digest, n,
                      tuple(bool(x) for x in hb.have), tuple(bool(x) for x in hb.agree),
                      hb.ages, 2)
    assert ac.decode(ac.encode_heartbeat(hb)) == hb
