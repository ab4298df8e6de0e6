"""MAVLink 2 framing on the hot path, driven by the `common` dialect's own message tables.

pymavlink's generated `pack`/`decode` are general and slow for a 100 Hz lockstep loop
(the payload's trailing zeros are stripped byte by byte in Python, every decode rebuilds
its field order). This module frames with the same tables (each message class's wire
order `ordered_fieldnames`, `lengths`, `unpacker` struct and `crc_extra`) and the same CRC
(`mcrf4xx`, CRC-16/MCRF4XX, what pymavlink's x25crc uses), in a few C-level calls. Tests
hold its bytes equal to pymavlink's `pack` and its decoding equal to pymavlink's `decode`
for every message the bridge uses. Messages not listed for fast decoding go to the
dialect's own `decode`.
"""

from __future__ import annotations

import hashlib
import struct

from pymavlink.dialects.v20 import common as mavlink2

from .signing import Signer

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_SIGN = struct.Struct("<BQ")

if mavlink2.mcrf4xx is not None:
    _mcrf4xx = mavlink2.mcrf4xx

    def crc16(data: bytes, crc_extra: int) -> int:
        return _mcrf4xx(bytes((crc_extra,)), _mcrf4xx(data, 0xFFFF))
else:  # pragma: no cover - fastcrc is a pymavlink dependency on every platform we run
    def crc16(data: bytes, crc_extra: int) -> int:
        crc = mavlink2.x25crc(data)
        crc.accumulate(bytes((crc_extra,)))
        return crc.crc


class _Spec:
    def __init__(self, cls):
        self.cls = cls
        self.id = cls.id
        self.crc_extra = cls.crc_extra
        self.unpacker = cls.unpacker
        self.size = cls.unpacker.size
        # (name, number of struct items, is a char array) in wire order
        fields = []
        for name, length, array_length, ftype in zip(cls.ordered_fieldnames, cls.lengths, cls.array_lengths,
                                                      _wire_types(cls)):
            fields.append((name, length, ftype == "char"))
        self.fields = tuple(fields)
        self.scalar_only = all(length == 1 for _, length, _ in fields)
        self.plain = self.scalar_only and not any(is_char for _, _, is_char in fields)
        self.names = tuple(name for name, _, _ in fields)


def _wire_types(cls):
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    return [types[name] for name in cls.ordered_fieldnames]


_SPECS: dict[int, _Spec] = {}


def spec_of(msgid: int) -> _Spec | None:
    spec = _SPECS.get(msgid)
    if spec is None and msgid in mavlink2.mavlink_map:
        spec = _SPECS[msgid] = _Spec(mavlink2.mavlink_map[msgid])
    return spec


class FastMessage:
    """A decoded message: its fields as attributes, and pymavlink's accessors we use."""

    def __init__(self, msgid: int, name: str, system_id: int, component_id: int, seq: int):
        self._msgid = msgid
        self._name = name
        self._ids = (system_id, component_id)
        self._seq = seq

    def get_msgId(self) -> int:
        return self._msgid

    def get_type(self) -> str:
        return self._name

    def get_srcSystem(self) -> int:
        return self._ids[0]

    def get_srcComponent(self) -> int:
        return self._ids[1]

    def get_seq(self) -> int:
        return self._seq


class Packer:
    """Frames dialect message objects as MAVLink 2 (signed when a Signer is given)."""

    def __init__(self, system_id: int, component_id: int, signer: Signer | None = None):
        self.system_id = system_id
        self.component_id = component_id
        self.signer = signer
        self.seq = 0

    def pack(self, message) -> bytes:
        spec = spec_of(message.id)
        flat = []
        append, extend = flat.append, flat.extend
        for name, length, is_char in spec.fields:
            value = getattr(message, name)
            if is_char:
                append(value.encode("ascii", "replace") if isinstance(value, str) else value)
            elif length == 1:
                append(value)
            else:
                extend(value)
        payload = spec.unpacker.pack(*flat)
        payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 drops trailing zeros
        signer = self.signer
        msgid = spec.id
        head = _HEADER.pack(0xFD, len(payload), 1 if signer else 0, 0, self.seq, self.system_id,
                            self.component_id, msgid & 0xFFFF, msgid >> 16) + payload
        self.seq = (self.seq + 1) & 0xFF
        frame = head + _CRC.pack(crc16(head[1:], spec.crc_extra))
        if signer is not None:
            frame += _SIGN.pack(signer.link_id, signer.next_timestamp())[:7]
            frame += hashlib.sha256(signer.key + frame).digest()[:6]
        return frame


def decode_v2(frame: bytes, fast_ids) -> FastMessage | None | bool:
    """A MAVLink 2 frame (complete, maybe signed) whose id is in fast_ids: the message, or
    False on a bad CRC. None: not a fast id (decode it with the dialect)."""
    msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    if msgid not in fast_ids:
        return None
    spec = spec_of(msgid)
    n = frame[1]
    end = 10 + n
    if _CRC.unpack_from(frame, end)[0] != crc16(bytes(frame[1:end]), spec.crc_extra):
        return False
    payload = bytes(frame[10:end])
    if n < spec.size:
        payload += bytes(spec.size - n)
    values = spec.unpacker.unpack(payload[: spec.size])
    message = FastMessage(msgid, spec.cls.msgname, frame[5], frame[6], frame[4])
    attributes = message.__dict__
    if spec.plain:
        attributes.update(zip(spec.names, values))
    elif spec.scalar_only:
        for (name, _, is_char), value in zip(spec.fields, values):
            attributes[name] = value.split(b"\x00", 1)[0].decode("ascii", "replace") if is_char else value
    else:
        i = 0
        for name, length, is_char in spec.fields:
            if is_char:
                attributes[name] = values[i].split(b"\x00", 1)[0].decode("ascii", "replace")
                i += 1
            elif length == 1:
                attributes[name] = values[i]
                i += 1
            else:
                attributes[name] = list(values[i:i + length])
                i += length
    return message
