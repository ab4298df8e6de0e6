"""MAVLink 2 framing on the hot path, driven by the `common` dialect's own message tables.

pymavlink's generated `pack`/`decode` are general and slow for a 100 Hz lockstep loop
(the payload's trailing zeros are stripped byte by byte in Python, every decode rebuilds
its field order and a message object field by field). This module works from the same
tables (each message class's wire order `ordered_fieldnames`, `lengths`, `unpacker` struct
and `crc_extra`) and the same CRC (`mcrf4xx`, CRC-16/MCRF4XX, what pymavlink's x25crc
uses), in a few C-level calls:

  * `Packer` frames a `Payload` (header, sequence number, CRC, signature): one framing for
    everything sent. A dialect message object is first turned into its `Payload`.
  * `Template` builds the payload of a message whose trailing fields are constant: the
    leading values are packed by one struct per call, the constant rest once, up front.
  * `decode_v2` decodes a frame into a `FastMessage`: a tuple of the sequence number, the
    sender's ids and the payload's values, unpacked by one struct, with the fields as
    read-only attributes (long arrays stay packed until they are read).

Tests hold the bytes equal to pymavlink's `pack` and the decoding equal to pymavlink's
`decode`, for the bridge's own messages and for a sample of every message of the dialect.
Messages not listed for fast decoding go to the dialect's own `decode`.
"""

from __future__ import annotations

import operator
import re
import struct
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from .signing import Signer

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_SIGN = struct.Struct("<BQ")
_HEADER_FIELDS = "<4xBBB3x"  # seq, system id, component id out of the 10-byte v2 header
_ZEROS = bytes(256)          # what a payload's stripped trailing zeros are restored from
_BYTE = tuple(bytes((i,)) for i in range(256))
_PACKED_ARRAY = 17           # arrays this long stay packed in a decoded message until read

if mavlink2.mcrf4xx is not None:
    _mcrf4xx = mavlink2.mcrf4xx

    def checksum(data: bytes, crc_extra: bytes) -> int:
        """The frame CRC of data (the frame after its magic byte) and the message's CRC_EXTRA byte."""
        return _mcrf4xx(crc_extra, _mcrf4xx(data, 0xFFFF))
else:  # pragma: no cover - fastcrc is a pymavlink dependency on every platform we run
    def checksum(data: bytes, crc_extra: bytes) -> int:
        """The frame CRC of data (the frame after its magic byte) and the message's CRC_EXTRA byte."""
        crc = mavlink2.x25crc(data)
        crc.accumulate(crc_extra)
        return crc.crc


def c_string(raw: bytes | str) -> str:
    """A char[N] field as text: up to the first NUL (none when the field is full), ASCII with
    undecodable bytes replaced. That is how pymavlink's dialect decodes char arrays; a field
    still in bytes (a FastMessage's, an older pymavlink's) is decoded the same way."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


class Payload(NamedTuple):
    """A message's payload ready for framing (trailing zeros not yet stripped)."""

    msgid: int
    crc_extra: int
    data: bytes

    def message(self):
        """The dialect's message object with these contents (for pymavlink's own tools)."""
        return mavlink2.MAVLink(None).decode(bytearray(Packer(0, 0).pack(self)))


class FastMessage(tuple):
    """A decoded message: (seq, system id, component id, *payload values) with pymavlink's
    accessors we use. Each message type has a subclass (`message_class`) whose fields are
    read-only attributes; an array field is a tuple (pymavlink gives a list)."""

    __slots__ = ()
    _msgid = -1
    _name = ""
    _spans: dict[str, tuple[int, int]] = {}  # field name -> (first, end) index in the tuple

    def span(self, first: str, last: str) -> tuple:
        """The values of the fields from `first` through `last` in wire order, short arrays
        flattened (a long one is its packed bytes): one slice, for a run of scalar fields."""
        return self[self._spans[first][0]:self._spans[last][1]]

    def get_msgId(self) -> int:
        return self._msgid

    def get_type(self) -> str:
        return self._name

    def get_seq(self) -> int:
        return self[0]

    def get_srcSystem(self) -> int:
        return self[1]

    def get_srcComponent(self) -> int:
        return self[2]


class _Field(NamedTuple):
    name: str
    code: str       # struct code: 'Q', 'f', 's', ...
    count: int      # struct items (1 for a scalar or a char array)
    width: int      # elements: the array length, the char array's bytes, 1 for a scalar


class _Spec:
    """What the dialect's tables say about one message, compiled for framing and decoding."""

    def __init__(self, cls):
        self.cls = cls
        self.id = cls.id
        self.crc_extra = cls.crc_extra
        self.crc_extra_byte = _BYTE[cls.crc_extra]
        self.unpacker = cls.unpacker
        self.size = cls.unpacker.size
        self.fields = _fields_of(cls)
        self.frame_struct, self.message_class = _decoding(cls, self.fields)


def _fields_of(cls) -> tuple[_Field, ...]:
    """The payload's fields in wire order, from the class's struct format (one token each)."""
    tokens = re.findall(r"(\d*)([a-zA-Z?])", cls.unpacker.format.lstrip("<>=!@"))
    if len(tokens) != len(cls.ordered_fieldnames):
        raise ValueError(f"{cls.msgname}: struct format {cls.unpacker.format!r} does not match its fields")
    return tuple(_Field(name, code, length, int(width or 1))
                 for name, length, (width, code) in zip(cls.ordered_fieldnames, cls.lengths, tokens))


def _decoding(cls, fields: tuple[_Field, ...]) -> tuple[struct.Struct, type]:
    """The struct that unpacks a frame (its payload padded to full size) into a FastMessage's
    items, and the message class that names them. An array of `_PACKED_ARRAY` elements or
    more stays one bytes item, unpacked when read: such arrays (covariances, spare data)
    are mostly not read at all, and unpacking them would make a float object per element."""
    codes = [_HEADER_FIELDS]
    spans: dict[str, tuple[int, int]] = {}
    attributes = {"__slots__": (), "_msgid": cls.id, "_name": cls.msgname, "_spans": spans}
    index = 3  # after seq, system id, component id
    for field in fields:
        if field.name in vars(FastMessage):
            raise ValueError(f"{cls.msgname}.{field.name} would hide FastMessage.{field.name}")
        if field.code == "s":
            codes.append(f"{field.width}s")
            accessor = property(lambda self, i=index: c_string(self[i]))
            items = 1
        elif field.count == 1:
            codes.append(field.code)
            accessor, items = property(operator.itemgetter(index)), 1
        elif field.count < _PACKED_ARRAY:
            codes.append(f"{field.count}{field.code}")
            accessor, items = property(operator.itemgetter(slice(index, index + field.count))), field.count
        else:
            array = struct.Struct(f"<{field.count}{field.code}")
            codes.append(f"{array.size}s")
            accessor, items = property(lambda self, i=index, unpack=array.unpack: unpack(self[i])), 1
        attributes[field.name] = accessor
        spans[field.name] = (index, index + items)
        index += items
    frame_struct = struct.Struct("".join(codes))
    if frame_struct.size != 10 + cls.unpacker.size:
        raise ValueError(f"{cls.msgname}: decoding layout of {frame_struct.size - 10} bytes, payload of "
                         f"{cls.unpacker.size}")
    return frame_struct, type(f"Fast_{cls.msgname}", (FastMessage,), attributes)


_SPECS: dict[int, _Spec] = {}


def spec_of(msgid: int) -> _Spec | None:
    spec = _SPECS.get(msgid)
    if spec is None and msgid in mavlink2.mavlink_map:
        spec = _SPECS[msgid] = _Spec(mavlink2.mavlink_map[msgid])
    return spec


def payload_of(message) -> Payload:
    """The payload of a dialect message object (its fields read one by one)."""
    spec = spec_of(message.get_msgId())  # not .id: some messages have a field named id
    flat = []
    append, extend = flat.append, flat.extend
    for field in spec.fields:
        value = getattr(message, field.name)
        if field.code == "s":
            append(value.encode("ascii", "replace") if isinstance(value, str) else value)
        elif field.count == 1:
            append(value)
        else:
            extend(value)
    return Payload(spec.id, spec.crc_extra, spec.unpacker.pack(*flat))


class Template:
    """The payloads of one message whose trailing fields are constant: `payload(*values)`
    packs the leading `n_items` struct items (in wire order; an array may be cut short)
    and appends the rest of `template`, a dialect message, packed once."""

    def __init__(self, template, n_items: int):
        spec = spec_of(template.get_msgId())
        self.msgid, self.crc_extra = spec.id, spec.crc_extra
        codes, left = [], n_items
        for field in spec.fields:
            if left == 0:
                break
            take = min(field.count, left)
            codes.append(f"{field.width}s" if field.code == "s" else f"{take}{field.code}")
            left -= take
        if left:
            raise ValueError(f"{spec.cls.msgname} has fewer than {n_items} struct items")
        self.head = struct.Struct("<" + "".join(codes))
        self.tail = payload_of(template).data[self.head.size:]

    def payload(self, *values) -> Payload:
        # tuple.__new__ builds the NamedTuple without its Python-level __new__ (once per message sent)
        return tuple.__new__(Payload, (self.msgid, self.crc_extra, self.head.pack(*values) + self.tail))


class Packer:
    """Frames payloads (or dialect message objects) as MAVLink 2, signed when a Signer is given."""

    def __init__(self, system_id: int, component_id: int, signer: Signer | None = None):
        self.system_id = system_id
        self.component_id = component_id
        self.signer = signer
        self.seq = 0

    def pack(self, message) -> bytes:
        if type(message) is not Payload:
            message = payload_of(message)
        msgid, crc_extra, payload = message
        payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 drops trailing zeros
        signer = self.signer
        head = _HEADER.pack(0xFD, len(payload), 1 if signer else 0, 0, self.seq, self.system_id,
                            self.component_id, msgid & 0xFFFF, msgid >> 16) + payload
        self.seq = (self.seq + 1) & 0xFF
        frame = head + _CRC.pack(checksum(head[1:], _BYTE[crc_extra]))
        if signer is not None:
            frame += _SIGN.pack(signer.link_id, signer.next_timestamp())[:7]
            frame += signer.signature(frame)
        return frame


def decode_v2(frame: bytes, fast_ids) -> FastMessage | None | bool:
    """A MAVLink 2 frame (complete, maybe signed) whose id is in fast_ids: the message, or
    False on a bad CRC. None: not a fast id (decode it with the dialect)."""
    msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    if msgid not in fast_ids:
        return None
    spec = _SPECS.get(msgid) or spec_of(msgid)
    end = 10 + frame[1]
    head = frame[:end]
    if _CRC.unpack_from(frame, end)[0] != checksum(head[1:], spec.crc_extra_byte):
        return False
    if end < 10 + spec.size:
        head += _ZEROS[: 10 + spec.size - end]
    return spec.message_class(spec.frame_struct.unpack_from(head))
