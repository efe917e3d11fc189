"""The ``HBTAB`` packet: a heartbeat and one table fragment of its epoch in one packet
(``strategy.hb_tab = "one"``, shoal.vehicle.pace; docs/protocol.md "Packets").

Layout: byte 0 ``(version << 4) | HBTAB``, the heartbeat's body as
:func:`shoal.vehicle.acoustic.encode_heartbeat` writes it (its own header says how long it
is), then the ``TAB`` body after its epoch (origin, version, fragment index, count,
neighbour count, entries), one CRC.  :func:`decode` takes every packet: an HBTAB becomes an
:class:`HbTab` whose parts are exactly what the two packets alone decode to (each part is
checked by the codec's own strict decoder), anything else goes to
:func:`shoal.vehicle.acoustic.decode`.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

from . import acoustic as ac

#: bytes an HBTAB saves against its two packets sent apart: the fragment's kind, epoch, CRC
HBTAB_SAVING = 1 + 4 + 2
ENTRY_BYTES = 6


@dataclass(frozen=True, slots=True)
class HbTab:
    """A heartbeat and a table fragment of its epoch that travelled in one packet."""

    hb: ac.Heartbeat
    frag: ac.TabFragment


def _seal(kind: int, body: bytes) -> bytes:
    body = bytes(((ac.VERSION << 4) | kind,)) + body
    return body + (zlib.crc32(body) & 0xFFFF).to_bytes(2, "little")


def combine(hb: bytes, frag: bytes) -> bytes:
    """The HBTAB packet of an encoded heartbeat and an encoded table fragment of the same
    epoch (``len(hb) + len(frag) - HBTAB_SAVING`` bytes); ValueError if they are not."""
    if len(hb) < 15 or len(frag) < 15 or hb[0] & 0x0F != ac.HB or frag[0] & 0x0F != ac.TAB \
            or hb[1:5] != frag[1:5]:
        raise ValueError("combine() takes a heartbeat and a fragment of one epoch")
    return _seal(ac.HBTAB, hb[1:-2] + frag[5:-2])


def tab_bytes_beside_hb(max_bytes: int, nroster: int, age_bits: int = 0) -> int:
    """The largest TAB packet that still fits one HBTAB packet of ``max_bytes`` beside a
    heartbeat of ``nroster`` members with ``age_bits`` age buckets (0 when not one entry
    fits)."""
    room = max_bytes - ac.hb_size(nroster, age_bits) + HBTAB_SAVING
    return room if ac.entries_per_fragment(room) >= 1 else 0


def decode(data: bytes):
    """Any packet (:func:`shoal.vehicle.acoustic.decode`), an HBTAB as an :class:`HbTab`;
    :class:`shoal.vehicle.acoustic.PacketError` as the codec raises it."""
    data = bytes(data)
    if len(data) < 3 or data[0] & 0x0F != ac.HBTAB:
        return ac.decode(data)
    body = data[:-2]
    if zlib.crc32(body) & 0xFFFF != int.from_bytes(data[-2:], "little"):
        raise ac.PacketError("crc")
    if body[0] >> 4 != ac.VERSION:
        raise ac.PacketError("version")
    if len(body) < 13:
        raise ac.PacketError("malformed")
    flags, n = body[6], int.from_bytes(body[11:13], "little")
    end = 13 + 2 * ((n + 7) // 8) + (n * ac.AGE_BITS[(flags >> 1) & 3] + 7) // 8 \
        + (1 if flags & ac.FLAG_PLAN_AGE else 0)
    if len(body) < end + 8:
        raise ac.PacketError("malformed")
    hb = ac.decode(_seal(ac.HB, body[1:end]))
    frag = ac.decode(_seal(ac.TAB, body[1:5] + body[end:]))
    return HbTab(hb, frag)
