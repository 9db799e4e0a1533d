"""Protobuf wire bytes written straight from numbers and arrays (SerializeToString's bytes).

The simulator sends five fixed-shape messages every tick. Filling protobuf objects field
by field and serialising them is the costly part in Python; writing the proto3 wire
format directly (tag, length, little-endian doubles from `ndarray.tobytes()`) is a small
fraction of it. The tags come from the generated descriptors
(`Fields(JointState).position`), so the schema stays declared once in `schemas/`; tests
check every builder against `SerializeToString` byte for byte.

proto3 rules kept here (so the bytes are protobuf's own): fields in number order, a scalar
equal to its default (0, 0.0 — but not -0.0 —, false, "") is not written, an empty
repeated field is not written, repeated scalars are packed, a present sub-message is
written even when empty.
"""

from __future__ import annotations

import struct

import numpy as np
from google.protobuf.descriptor import FieldDescriptor

_VARINT, _I64, _LEN = 0, 1, 2
_PACK_D = struct.Struct("<d").pack
_ZERO_D = bytes(8)


def varint(n: int) -> bytes:
    """Unsigned LEB128; negative ints as protobuf writes int32/int64 (10 bytes)."""
    if n < 0:
        n += 1 << 64
    if n < 0x80:
        return bytes((n,))
    out = bytearray()
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


_SMALL = [bytes((i,)) for i in range(128)]


def _len(n: int) -> bytes:
    return _SMALL[n] if n < 128 else varint(n)


def tag(number: int, wire_type: int) -> bytes:
    return varint((number << 3) | wire_type)


class Fields:
    """The tag of every field of a message type, by name, from its descriptor:
    `Fields(JointState).position` is the packed-field tag of `position`."""

    def __init__(self, cls):
        for fd in cls.DESCRIPTOR.fields:
            if fd.type in (
                FieldDescriptor.TYPE_DOUBLE,
                FieldDescriptor.TYPE_FIXED64,
                FieldDescriptor.TYPE_SFIXED64,
            ):
                wire = _I64
            elif fd.type in (
                FieldDescriptor.TYPE_FLOAT,
                FieldDescriptor.TYPE_FIXED32,
                FieldDescriptor.TYPE_SFIXED32,
                FieldDescriptor.TYPE_SINT32,
                FieldDescriptor.TYPE_SINT64,
            ):
                # Not used by the hot paths; refuse rather than write them wrong.
                wire = None
            elif fd.type in (
                FieldDescriptor.TYPE_MESSAGE,
                FieldDescriptor.TYPE_STRING,
                FieldDescriptor.TYPE_BYTES,
            ):
                wire = _LEN
            else:
                wire = _VARINT
            repeated = fd.is_repeated
            if wire is None:
                continue
            # Packed repeated scalars are length-delimited.
            t = tag(fd.number, _LEN if repeated else wire)
            setattr(self, fd.name, t)


# Field writers: each returns the field's bytes, or b"" when proto3 leaves it out.
def double(t: bytes, v: float) -> bytes:
    b = _PACK_D(v)
    return b"" if b == _ZERO_D else t + b


def uint(t: bytes, v: int) -> bytes:
    """uint32/uint64/int32/int64/enum/bool scalar."""
    return t + (_SMALL[v] if 0 <= v < 128 else varint(v)) if v else b""


def string(t: bytes, s: str) -> bytes:
    if not s:
        return b""
    b = s.encode()
    return t + _len(len(b)) + b


def message(t: bytes, payload: bytes) -> bytes:
    """A present sub-message (written even when empty, as protobuf does)."""
    return t + _len(len(payload)) + payload


def packed_doubles(t: bytes, values: np.ndarray) -> bytes:
    """repeated double from a float64 array (native little-endian on every host we run)."""
    n = values.shape[0]
    if not n:
        return b""
    return t + _len(8 * n) + values.astype("<f8", copy=False).tobytes()


def packed_bools(t: bytes, values: np.ndarray) -> bytes:
    n = values.shape[0]
    if not n:
        return b""
    return t + _len(n) + values.astype(np.uint8, copy=False).tobytes()


# Header and Timestamp, used by every ragno message (schemas/ragno/msgs/common.proto).
_TS_SECONDS, _TS_NANOS = tag(1, _VARINT), tag(2, _VARINT)
_H_STAMP, _H_SEQ, _H_FRAME = tag(1, _LEN), tag(2, _VARINT), tag(3, _LEN)


def header(stamp_ns: int, seq: int, frame_id: str = "") -> bytes:
    """The bytes of a Header{stamp, seq, frame_id} field body (stamp always present)."""
    sec, nanos = divmod(stamp_ns, 1_000_000_000)
    stamp = uint(_TS_SECONDS, sec) + uint(_TS_NANOS, nanos)
    return message(_H_STAMP, stamp) + uint(_H_SEQ, seq) + string(_H_FRAME, frame_id)
