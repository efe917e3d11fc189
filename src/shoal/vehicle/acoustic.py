"""The vehicle-to-vehicle packet codec inside ``Tx``/``Rx`` payloads (docs/protocol.md).

Compact fixed-layout binary (``struct``, little endian), one packet per acoustic
transmission, at most ``channel.max_packet_bytes`` bytes.  Every packet is

    byte 0      (version << 4) | kind
    ...         kind-specific body
    last 2      CRC-32 of everything before, low 16 bits

so a corrupted payload is recognised and dropped (counted), never acted on.  Ids are u16
(the protocol carries swarms of up to 65535 vehicles), coordinates int16 centimetres
(+-327 m, far beyond any camera range), epochs a (number u16, coordinator u16) pair.

Kinds:

* ``TAB``  one fragment of a neighbour table (Alg. 1 line 4: ``{R_i, N_Ri, {p_ij}}``):
  epoch, origin, version (16-bit hash of the whole table, so fragments of two different
  tables of one origin never mix), fragment index and count, neighbour count, then
  ``(j u16, x i16, y i16)`` entries.
* ``HB``   heartbeat and digest announcement: epoch, phase, flags, digest (u32, 0 = none
  yet), then two bitmaps over the epoch's roster (sorted, bit k = k-th member): tables
  held (``have``), members heard announcing the same digest (``agree``); then the sender's
  *freshness* of every member, ``age_bits`` (0, 1, 2 or 4, in the flags) bits each: bucket
  ``k`` means "evidence of life younger than (k + 1) * lost_after / 2**age_bits", the top
  value "none" (docs/protocol.md, liveness).  With flag ``FLAG_PLAN_AGE`` one more byte
  follows: how long ago the sender planned, in ``PLAN_AGE_RES`` s steps, saturated at 255
  (``strategy.settle_wait = "heard"``, shoal.vehicle.legclock); without the flag the packet
  is the older layout, byte for byte.
* ``EPOCH`` a coordinator's roster for a new epoch: bitmap over ids 1..8*len.
* ``JOIN`` a vehicle outside the current epoch (late, restarted, excluded) or in conflict
  asks the coordinator for an epoch that includes it; relayed a bounded number of hops.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

VERSION = 1
TAB, HB, EPOCH, JOIN, HBTAB = 1, 2, 3, 4, 5  # HBTAB: shoal.vehicle.hbtab decodes it
KIND_NAMES = {TAB: "tab", HB: "hb", EPOCH: "epoch", JOIN: "join", HBTAB: "hbtab"}

PHASES = ("scan", "share", "plan", "transit", "adwcc", "arrived", "consensus", "rejoin",
          "lost")
PHASE_CODE = {p: k for k, p in enumerate(PHASES)}
#: HB flag: the sender has planned in this epoch (its digest is final)
FLAG_COMMITTED = 1
#: HB flags bits 1-2: the index of age_bits in AGE_BITS
AGE_BITS = (0, 1, 2, 4)
#: HB flag bit 3: a plan-age byte ends the body (shoal.vehicle.legclock)
FLAG_PLAN_AGE = 8
#: s per step of the plan-age byte (255 steps: "at least 127.5 s ago")
PLAN_AGE_RES = 0.5
#: JOIN reasons
JOIN_IN, JOIN_CONFLICT = 0, 1

MAX_ID = 0xFFFF
CM = 100.0
_I16 = 32767

_TAB_HEAD = struct.Struct("<BHHHHBBH")  # kind, en, ec, origin, ver, idx, nfrag, count
_ENTRY = struct.Struct("<Hhh")
_HB_HEAD = struct.Struct("<BHHBBIH")  # kind, en, ec, phase, flags, digest, nroster
_EPOCH_HEAD = struct.Struct("<BHHB")  # kind, en, ec, bitmap bytes
_JOIN = struct.Struct("<BHHHBBH")  # kind, en, ec, joiner, reason, hops, nonce
_CRC = struct.Struct("<H")

Epoch = tuple[int, int]  # (number, coordinator id); epoch 0 is (0, 0)
Entry = tuple[int, float, float]  # (neighbour id, x m, y m)


class PacketError(ValueError):
    """A payload that is not a valid packet; ``reason`` names the drop counter."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True, slots=True)
class TabFragment:
    epoch: Epoch
    origin: int
    version: int
    index: int
    nfrag: int
    count: int
    entries: tuple[Entry, ...]


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """A heartbeat.  ``have_mask`` / ``agree_mask`` are the two bitmaps as integers (bit k =
    k-th roster member) and ``ages_arr`` the ages as a read-only int64 array: derived from
    the tuples when not given (the decoder gives them straight from the bytes), never
    compared; receivers use them to update their state with a few whole-roster operations
    instead of a Python step per member (docs/scaling.md)."""

    epoch: Epoch
    phase: str
    committed: bool
    digest: int
    nroster: int
    have: tuple[bool, ...]
    agree: tuple[bool, ...]
    ages: tuple[int, ...] = ()  # per roster member, 0 .. 2**age_bits - 1 (top = none)
    age_bits: int = 0
    have_mask: int = field(default=-1, compare=False, repr=False)
    agree_mask: int = field(default=-1, compare=False, repr=False)
    ages_arr: np.ndarray | None = field(default=None, compare=False, repr=False)
    #: s since the sender planned (a multiple of PLAN_AGE_RES, at most 255 of them); None:
    #: not sent (the older layout)
    plan_age: float | None = None

    def __post_init__(self):
        if self.have_mask < 0:
            object.__setattr__(self, "have_mask", mask_of(self.have))
        if self.agree_mask < 0:
            object.__setattr__(self, "agree_mask", mask_of(self.agree))
        if self.ages_arr is None:
            a = np.asarray(self.ages, dtype=np.int64).reshape(-1)
            a.flags.writeable = False
            object.__setattr__(self, "ages_arr", a)


@dataclass(frozen=True, slots=True)
class EpochAnnounce:
    epoch: Epoch
    roster: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class Join:
    epoch: Epoch
    joiner: int
    reason: int
    hops: int
    nonce: int


Packet = TabFragment | Heartbeat | EpochAnnounce | Join


# ------------------------------------------------------------------------ helpers
def _seal(body: bytes) -> bytes:
    return body + _CRC.pack(zlib.crc32(body) & 0xFFFF)


def _kind(k: int) -> int:
    return (VERSION << 4) | k


def _check_id(v: int, what: str) -> int:
    v = int(v)
    if not 0 <= v <= MAX_ID:
        raise ValueError(f"{what} {v} does not fit the protocol's u16 ids")
    return v


def quantise(v: float) -> float:
    """A coordinate as the wire carries it (int16 cm), clamped to the codec's range."""
    return max(-_I16, min(_I16, round(float(v) * CM))) / CM


def bits(flags: Sequence[bool]) -> bytes:
    """Bit ``k`` of the result is ``flags[k]`` (little-endian bit order within each byte)."""
    return np.packbits(np.asarray(flags, dtype=bool), bitorder="little").tobytes()


def unbits(data: bytes, n: int) -> tuple[bool, ...]:
    """The first ``n`` bits of ``data`` (inverse of :func:`bits`); IndexError if too short."""
    if n > 8 * len(data):
        raise IndexError(f"{n} bits from {len(data)} bytes")
    return tuple(np.unpackbits(np.frombuffer(data, dtype=np.uint8), count=n,
                               bitorder="little").astype(bool).tolist())


def mask_of(flags: Sequence[bool]) -> int:
    """The flags as an integer bit set (bit k = ``flags[k]``)."""
    return int.from_bytes(bits(flags), "little")


def mask_bits(mask: int, n: int) -> tuple[bool, ...]:
    """The first ``n`` bits of an integer bit set (inverse of :func:`mask_of`)."""
    return unbits(mask.to_bytes((n + 7) // 8, "little"), n) if n else ()


def entries_per_fragment(max_bytes: int) -> int:
    return (max_bytes - _TAB_HEAD.size - _CRC.size) // _ENTRY.size


def hb_size(nroster: int, age_bits: int = 1) -> int:
    return _HB_HEAD.size + 2 * ((nroster + 7) // 8) + (nroster * age_bits + 7) // 8 + _CRC.size


def best_age_bits(nroster: int, max_bytes: int) -> int:
    """The finest age resolution whose heartbeat fits the packet (0 if none does)."""
    return max((b for b in AGE_BITS if hb_size(nroster, b) <= max_bytes), default=0)


def pack(values: Sequence[int], width: int) -> bytes:
    """Little-endian bit packing of ``width``-bit values (width 1, 2 or 4): value ``k``
    occupies bits ``k * width .. k * width + width - 1``, least significant bit first."""
    if width not in (1, 2, 4):
        raise ValueError(f"width must be 1, 2 or 4, not {width}")
    v = np.asarray(values, dtype=np.int64).reshape(-1) & ((1 << width) - 1)
    planes = (v[:, None] >> np.arange(width)) & 1  # value k's bits, least significant first
    return np.packbits(planes.astype(np.uint8).reshape(-1), bitorder="little").tobytes()


def unpack(data: bytes, n: int, width: int) -> tuple[int, ...]:
    """The first ``n`` ``width``-bit values of ``data`` (inverse of :func:`pack`)."""
    if width not in (1, 2, 4):
        raise ValueError(f"width must be 1, 2 or 4, not {width}")
    if n * width > 8 * len(data):
        raise IndexError(f"{n} values of {width} bits from {len(data)} bytes")
    b = np.unpackbits(np.frombuffer(data, dtype=np.uint8), count=n * width, bitorder="little")
    vals = b.reshape(n, width).astype(np.int64) << np.arange(width)
    return tuple(vals.sum(axis=1).tolist())


def epoch_size(max_id: int) -> int:
    return _EPOCH_HEAD.size + (max_id + 7) // 8 + _CRC.size


def check_capacity(max_bytes: int, count: int) -> None:
    """Raise ValueError if a swarm of ``count`` cannot speak this protocol in such packets."""
    if entries_per_fragment(max_bytes) < 1:
        raise ValueError(f"channel.max_packet_bytes={max_bytes} cannot hold one table entry "
                         f"(needs >= {_TAB_HEAD.size + _ENTRY.size + _CRC.size})")
    for what, size in (("heartbeat", hb_size(count, 1)), ("epoch roster", epoch_size(count))):
        if size > max_bytes:
            raise ValueError(f"a {what} for {count} vehicles needs {size} bytes > "
                             f"channel.max_packet_bytes={max_bytes}")
    if count > MAX_ID:
        raise ValueError(f"{count} vehicles exceed the protocol's u16 ids")


# ------------------------------------------------------------------------ encoders
def table_version(entries: Sequence[Entry]) -> int:
    """16-bit identity of a (quantised) table, so fragments of different tables never mix."""
    return zlib.crc32(b"".join(_ENTRY.pack(j, round(x * CM), round(y * CM))
                               for j, x, y in entries)) & 0xFFFF


def encode_table(epoch: Epoch, origin: int, entries: Sequence[Entry], max_bytes: int
                 ) -> list[bytes]:
    """The fragments of one neighbour table (at least one, even for no neighbours)."""
    q = [(_check_id(j, "neighbour id"), quantise(x), quantise(y)) for j, x, y in entries]
    per = entries_per_fragment(max_bytes)
    if per < 1:
        raise ValueError(f"max_packet_bytes={max_bytes} cannot hold one table entry")
    nfrag = max(1, -(-len(q) // per))
    if nfrag > 255:
        raise ValueError(f"table of {len(q)} entries needs {nfrag} > 255 fragments")
    ver = table_version(q)
    out = []
    for k in range(nfrag):
        chunk = q[k * per:(k + 1) * per]
        body = _TAB_HEAD.pack(_kind(TAB), epoch[0], epoch[1], _check_id(origin, "origin"), ver,
                              k, nfrag, len(q))
        body += b"".join(_ENTRY.pack(j, round(x * CM), round(y * CM)) for j, x, y in chunk)
        out.append(_seal(body))
    return out


def encode_heartbeat(hb: Heartbeat) -> bytes:
    if hb.age_bits not in AGE_BITS:
        raise ValueError(f"age_bits must be one of {AGE_BITS}")
    flags = (FLAG_COMMITTED if hb.committed else 0) | (AGE_BITS.index(hb.age_bits) << 1) \
        | (FLAG_PLAN_AGE if hb.plan_age is not None else 0)
    body = _HB_HEAD.pack(_kind(HB), hb.epoch[0], hb.epoch[1], PHASE_CODE[hb.phase], flags,
                         hb.digest & 0xFFFFFFFF, hb.nroster)
    for bm in (hb.have, hb.agree):
        if len(bm) != hb.nroster:
            raise ValueError("heartbeat bitmaps must have one bit per roster member")
        body += bits(bm)
    if hb.age_bits:
        if len(hb.ages) != hb.nroster:
            raise ValueError("heartbeat ages must have one value per roster member")
        body += pack(hb.ages, hb.age_bits)
    if hb.plan_age is not None:
        body += bytes((plan_age_steps(hb.plan_age),))
    return _seal(body)


def plan_age_steps(age: float) -> int:
    """The plan-age byte of ``age`` s: whole ``PLAN_AGE_RES`` steps, rounded down (so the
    receiver's ``now - age`` is never before the true plan time), 0 .. 255."""
    if not age >= 0.0:
        raise ValueError("plan_age must be >= 0")
    return min(255, int(age / PLAN_AGE_RES))


def encode_epoch(epoch: Epoch, roster: Sequence[int]) -> bytes:
    roster = sorted({_check_id(v, "member") for v in roster})
    if not roster or roster[0] < 1:
        raise ValueError("a roster holds ids >= 1")
    flags = np.zeros(roster[-1], dtype=bool)
    flags[np.asarray(roster) - 1] = True
    bm = bits(flags)
    if len(bm) > 255:
        raise ValueError("roster bitmap exceeds 255 bytes")
    return _seal(_EPOCH_HEAD.pack(_kind(EPOCH), epoch[0], epoch[1], len(bm)) + bm)


def encode_join(j: Join) -> bytes:
    return _seal(_JOIN.pack(_kind(JOIN), j.epoch[0], j.epoch[1], _check_id(j.joiner, "joiner"),
                            j.reason, j.hops, j.nonce & 0xFFFF))


# ------------------------------------------------------------------------ decoder
def decode(data: bytes) -> Packet:
    """One packet, or :class:`PacketError` (reason ``short``, ``crc``, ``version``, ``kind``,
    ``malformed``).

    Memoised on the bytes (packets are immutable values, decoding is a pure function): a
    broadcast reaches hundreds of receivers with the same payload, the in-process runner
    decodes it once.  Errors are not cached (raised again every time)."""
    return _decode(bytes(data))


@lru_cache(maxsize=512)
def _decode(data: bytes) -> Packet:
    if len(data) < 1 + _CRC.size:
        raise PacketError("short")
    body, (crc,) = data[:-_CRC.size], _CRC.unpack(data[-_CRC.size:])
    if zlib.crc32(body) & 0xFFFF != crc:
        raise PacketError("crc")
    if body[0] >> 4 != VERSION:
        raise PacketError("version")
    try:
        return _DECODERS[body[0] & 0x0F](body)
    except KeyError:
        raise PacketError("kind") from None
    except (struct.error, IndexError, ValueError):
        raise PacketError("malformed") from None


def _dec_tab(body: bytes) -> TabFragment:
    _, en, ec, origin, ver, idx, nfrag, count = _TAB_HEAD.unpack_from(body)
    rest = body[_TAB_HEAD.size:]
    if len(rest) % _ENTRY.size or not 0 <= idx < nfrag or origin == 0:
        raise ValueError("bad table fragment")
    ents = tuple((j, x / CM, y / CM) for j, x, y in _ENTRY.iter_unpack(rest))
    if len(ents) > count:  # id 0 is a rock point (shoal.vehicle.rocks)
        raise ValueError("bad table entries")
    return TabFragment((en, ec), origin, ver, idx, nfrag, count, ents)


def _dec_hb(body: bytes) -> Heartbeat:
    _, en, ec, phase, flags, digest, n = _HB_HEAD.unpack_from(body)
    nb = (n + 7) // 8
    rest = body[_HB_HEAD.size:]
    width = AGE_BITS[(flags >> 1) & 3]
    extra = 1 if flags & FLAG_PLAN_AGE else 0
    if len(rest) != 2 * nb + (n * width + 7) // 8 + extra or phase >= len(PHASES) \
            or flags >> 4:
        raise ValueError("bad heartbeat")
    full = (1 << n) - 1
    have_mask, agree_mask = (int.from_bytes(rest[k * nb:(k + 1) * nb], "little") & full
                             for k in range(2))
    ages = unpack(rest[2 * nb:len(rest) - extra], n, width) if width else ()
    return Heartbeat((en, ec), PHASES[phase], bool(flags & FLAG_COMMITTED), digest, n,
                     mask_bits(have_mask, n), mask_bits(agree_mask, n), ages, width,
                     have_mask, agree_mask,
                     plan_age=rest[-1] * PLAN_AGE_RES if extra else None)


def _dec_epoch(body: bytes) -> EpochAnnounce:
    _, en, ec, nb = _EPOCH_HEAD.unpack_from(body)
    bm = body[_EPOCH_HEAD.size:]
    if len(bm) != nb:
        raise ValueError("bad roster")
    roster = tuple((np.flatnonzero(np.unpackbits(np.frombuffer(bm, dtype=np.uint8),
                                                 bitorder="little")) + 1).tolist())
    if not roster or ec not in roster:
        raise ValueError("a roster must be non-empty and hold its coordinator")
    return EpochAnnounce((en, ec), roster)


def _dec_join(body: bytes) -> Join:
    _, en, ec, joiner, reason, hops, nonce = _JOIN.unpack(body)
    if joiner == 0 or reason not in (JOIN_IN, JOIN_CONFLICT):
        raise ValueError("bad join")
    return Join((en, ec), joiner, reason, hops, nonce)


_DECODERS = {TAB: _dec_tab, HB: _dec_hb, EPOCH: _dec_epoch, JOIN: _dec_join}


def kind_of(data: bytes) -> str:
    """Counter name of a raw payload's kind (for per-kind traffic accounting)."""
    return KIND_NAMES.get(data[0] & 0x0F, "other") if data else "other"
