"""MAVLink 2 packets, written the way pymavlink writes them but at a fraction of its cost.

pymavlink builds a message object and then packs it (~45 µs a message here); the telemetry path sends a handful of
messages every guidance tick, so `Packer` packs field values straight into bytes with one precompiled `struct` per
message type (~5 µs), using pymavlink's own definitions (field order, wire order, CRC extra) and its CRC. The bytes
are identical to pymavlink's, signature included (tests/test_codec.py checks it). Parsing stays pymavlink's.

``MAVLINK20=1`` must be set before pymavlink is imported, or LANDING_TARGET loses its extension fields: importing
this module sets it.
"""
from __future__ import annotations

import hashlib
import os
import struct
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402  (after MAVLINK20)

x25crc = mavlink2.x25crc
try:  # pymavlink's fast CRC (the fastcrc package), called directly: its wrapper class costs 4 µs a packet
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover (pymavlink's pure-Python CRC)
    def _mcrf4xx(data: bytes) -> int:
        return x25crc(data).crc
MAGIC_V2 = 253
IFLAG_SIGNED = 0x01
_HEADER = struct.Struct("<BBBBBBBHB")
_SIG_HEAD = struct.Struct("<BQ")
_CRC = struct.Struct("<H")


@dataclass
class Signing:
    """MAVLink 2 signing state of the sender (https://mavlink.io/en/guide/message_signing.html).

    Attributes:
        key: the 32-byte secret.
        link_id: the link's id in each signature.
        timestamp: the next signature's timestamp (10 µs units since 2015-01-01), incremented per packet.
    """

    key: bytes
    link_id: int = 0
    timestamp: int = 0


class _Layout:
    __slots__ = ("st", "fields", "perm", "crc_extra", "msgid")

    def __init__(self, cls: type) -> None:
        self.st = cls.unpacker
        # (declaration index, is a numeric array) in wire order; char arrays are one bytes item in struct.
        self.fields = []
        for j, name in enumerate(cls.ordered_fieldnames):  # array_lengths are in wire order, fieldtypes in declaration order
            i = cls.fieldnames.index(name)
            self.fields.append((i, cls.array_lengths[j] > 0 and cls.fieldtypes[i] != "char"))
        self.perm = None if any(a for _, a in self.fields) else [i for i, _ in self.fields]
        self.crc_extra = bytes([cls.crc_extra])
        self.msgid = cls.id


class Packer:
    """MAVLink 2 packets from one system and component, with the sequence number shared by every packet.

    Args:
        sysid, compid: the sender's system and component id.
        signing: sign every packet with this state, or None.
    """

    def __init__(self, sysid: int, compid: int, signing: Signing | None = None) -> None:
        self.sysid, self.compid, self.signing = sysid, compid, signing
        self.seq = 0
        self._layouts: dict[type, _Layout] = {}

    def pack(self, cls: type, *values) -> bytes:  # noqa: ANN002
        """One packet of message class ``cls`` (a pymavlink ``MAVLink_*_message``) with ``values`` in the class's
        declaration order (``cls.fieldnames``), every field given; arrays as sequences, strings as bytes."""
        lay = self._layouts.get(cls)
        if lay is None:
            lay = self._layouts[cls] = _Layout(cls)
        perm = lay.perm
        if perm is not None:
            payload = lay.st.pack(*[values[i] for i in perm])
        else:
            wire = []
            for i, is_array in lay.fields:
                if is_array:
                    wire.extend(values[i])
                else:
                    wire.append(values[i])
            payload = lay.st.pack(*wire)
        payload = payload.rstrip(b"\x00") or b"\x00"  # MAVLink 2 trims trailing zeros (one byte stays)
        sg = self.signing
        mid = lay.msgid
        seq = self.seq
        self.seq = (seq + 1) & 0xFF
        buf = _HEADER.pack(MAGIC_V2, len(payload), IFLAG_SIGNED if sg else 0, 0, seq, self.sysid, self.compid,
                           mid & 0xFFFF, mid >> 16) + payload
        buf += _CRC.pack(_mcrf4xx(buf[1:] + lay.crc_extra))
        if sg is not None:
            buf += _SIG_HEAD.pack(sg.link_id, sg.timestamp)[:7]
            buf += hashlib.sha256(sg.key + buf).digest()[:6]
            sg.timestamp += 1
        return buf


def key_from_text(text: str) -> bytes:
    """The 32-byte signing secret from a key file's text: 64 hex digits are the key itself; anything else is a
    passphrase, hashed with SHA-256 as MAVProxy's ``signing setup`` does."""
    s = text.strip()
    if len(s) == 64:
        try:
            return bytes.fromhex(s)
        except ValueError:
            pass
    return hashlib.sha256(s.encode()).digest()


__all__ = ["Packer", "Signing", "key_from_text", "mavlink2", "x25crc"]
