"""The serial link's frame classes, one frozen dataclass per frame type of the spec.

Values are checked and normalised when a frame is built or decoded from a payload, so
no frame out of the spec's ranges exists (see ``ragno.link.protocol``'s docstring).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import struct
from collections.abc import Iterable
from typing import Any, ClassVar

from ragno.link.spec import (
    BYTE_TIME_S,
    CONSTANTS,
    ENUMS,
    FLAGS,
    INT_TYPES,
    RULE_CHECKS,
    SYNC,
    FieldSpec,
    FrameSpec,
    LengthError,
    ProtocolError,
    _camel,
    crc16,
    frame_specs,
)


def _to_int(value: Any, fs: FieldSpec, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ProtocolError(f"{where}: {value!r} is not a number")
    if not isinstance(value, numbers.Integral):
        if not math.isfinite(value):
            raise ProtocolError(f"{where}: {value!r} is not a finite number")
        value = round(value)
    value = int(value)
    if not fs.lo <= value <= fs.hi:
        raise ProtocolError(f"{where}: {value} is outside {fs.lo}..{fs.hi}")
    return value


def _scalar(value: Any, fs: FieldSpec, where: str) -> Any:
    if fs.enum is not None:
        if isinstance(value, fs.enum):
            return value
        try:
            return fs.enum(_to_int(value, fs, where))
        except ValueError as exc:  # ProtocolError is a ValueError: keep its message
            if isinstance(exc, ProtocolError):
                raise
            names = ", ".join(f"{m.name}={m.value}" for m in fs.enum)
            raise ProtocolError(
                f"{where}: {value!r} is not a {fs.enum.__name__} ({names})"
            ) from None
    v = _to_int(value, fs, where)
    if fs.flags is not None:
        if v & ~fs.flags_mask:
            raise ProtocolError(f"{where}: reserved {fs.flags.__name__} bits set in 0x{v:02X}")
        return fs.flags(v)
    return v


def _sequence(value: Any, count: int, where: str) -> list[Any]:
    if isinstance(value, (str, bytes, bytearray)) or not isinstance(value, Iterable):
        raise ProtocolError(f"{where}: expected a sequence of {count} values, got {value!r}")
    items = list(value)
    if len(items) != count:
        raise ProtocolError(f"{where}: expected {count} values, got {len(items)}")
    return items


def _normalise(value: Any, fs: FieldSpec, owner: str) -> Any:
    where = f"{owner}.{fs.name}"
    if fs.type == "bits":
        out = []
        for i, b in enumerate(_sequence(value, fs.count or 0, where)):
            if isinstance(b, bool) or (isinstance(b, numbers.Integral) and int(b) in (0, 1)):
                out.append(bool(b))
            elif type(b).__module__ == "numpy" and type(b).__name__ in ("bool", "bool_"):
                out.append(bool(b))  # numpy's bool is not a bool subclass
            else:
                raise ProtocolError(f"{where}[{i}]: {b!r} is not a bool")
        return tuple(out)
    if fs.count is not None:
        return tuple(
            _scalar(v, fs, f"{where}[{i}]") for i, v in enumerate(_sequence(value, fs.count, where))
        )
    return _scalar(value, fs, where)


class Frame:
    """Base of every frame dataclass. Subclasses are generated from the spec."""

    SPEC: ClassVar[FrameSpec]
    TYPE_ID: ClassVar[int]
    NAME: ClassVar[str]
    SIZE: ClassVar[int]
    PAYLOAD_LEN: ClassVar[int]
    REPLIES: ClassVar[tuple[type[Frame], ...]]
    seq: int

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for fs in self.SPEC.fields:
            object.__setattr__(self, fs.name, _normalise(getattr(self, fs.name), fs, owner))
        seq = self.seq
        if isinstance(seq, bool) or not isinstance(seq, numbers.Integral) or not 0 <= seq <= 255:
            raise ProtocolError(f"{owner}.seq: {seq!r} is not an integer in 0..255")
        object.__setattr__(self, "seq", int(seq))
        for rule in self.SPEC.rules:
            RULE_CHECKS[rule](self)

    def payload(self) -> bytes:
        """The payload bytes (without header and CRC)."""
        out = bytearray()
        for fs in self.SPEC.fields:
            value = getattr(self, fs.name)
            if fs.type == "bits":
                packed = sum(1 << i for i, b in enumerate(value) if b)
                out += packed.to_bytes(fs.size, "little")
            else:
                code = INT_TYPES[fs.type][0]
                values = value if fs.count is not None else (value,)
                out += struct.pack(f"<{len(values)}{code}", *(int(v) for v in values))
        return bytes(out)

    def encode(self) -> bytes:
        """The complete frame: sync, header, payload, CRC."""
        body = bytes((self.TYPE_ID, self.PAYLOAD_LEN, self.seq)) + self.payload()
        return SYNC + body + crc16(body).to_bytes(2, "little")

    @classmethod
    def from_payload(cls, payload: bytes, seq: int = 0) -> Frame:
        """Decode a payload of this frame type (fields are range-checked)."""
        if len(payload) != cls.PAYLOAD_LEN:
            raise LengthError(
                f"{cls.__name__}: payload is {len(payload)} bytes, expected {cls.PAYLOAD_LEN}"
            )
        kwargs: dict[str, Any] = {}
        for fs in cls.SPEC.fields:
            chunk = payload[fs.offset : fs.offset + fs.size]
            if fs.type == "bits":
                packed = int.from_bytes(chunk, "little")
                if packed >> (fs.count or 0):
                    raise ProtocolError(
                        f"{cls.__name__}.{fs.name}: unused bits set in 0x{packed:0{2 * fs.size}X}"
                    )
                kwargs[fs.name] = [bool(packed >> i & 1) for i in range(fs.count or 0)]
            else:
                code = INT_TYPES[fs.type][0]
                values = struct.unpack(f"<{fs.count or 1}{code}", chunk)
                kwargs[fs.name] = values if fs.count is not None else values[0]
        return cls(seq=seq, **kwargs)


def _make_class(fspec: FrameSpec) -> type[Frame]:
    def annotation(fs: FieldSpec) -> Any:
        base = fs.enum or fs.flags or (bool if fs.type == "bits" else int)
        return tuple[base, ...] if fs.count is not None else base

    fields = [(fs.name, annotation(fs)) for fs in fspec.fields]
    fields.append(("seq", int, dataclasses.field(default=0)))
    doc_fields = "".join(
        f"\n    {fs.name}: {fs.type}{f'[{fs.count}]' if fs.count else ''}"
        f"{f' ({fs.unit})' if fs.unit else ''} {fs.lo}..{fs.hi}. {fs.doc}"
        for fs in fspec.fields
    )
    cls = dataclasses.make_dataclass(
        _camel(fspec.name),
        fields,
        bases=(Frame,),
        frozen=True,
        kw_only=True,
        namespace={
            "__doc__": f"{fspec.name} (0x{fspec.id:02X}, {fspec.direction}, "
            f"{fspec.size} bytes): {fspec.doc}{doc_fields}",
            "SPEC": fspec,
            "TYPE_ID": fspec.id,
            "NAME": fspec.name,
            "SIZE": fspec.size,
            "PAYLOAD_LEN": fspec.payload_len,
            "__module__": "ragno.link.protocol",
        },
    )
    fspec.cls = cls
    return cls


FRAME_SPECS: list[FrameSpec] = frame_specs()
FRAME_TYPES: dict[int, type[Frame]] = {fs.id: _make_class(fs) for fs in FRAME_SPECS}
BY_NAME: dict[str, type[Frame]] = {c.NAME: c for c in FRAME_TYPES.values()}
for _cls in FRAME_TYPES.values():
    _cls.REPLIES = tuple(BY_NAME[n] for n in _cls.SPEC.replies)
FRAME_SIZE: dict[str, int] = {c.NAME: c.SIZE for c in FRAME_TYPES.values()}
MAX_FRAME_SIZE: int = max(FRAME_SIZE.values())
PAYLOAD_LEN: dict[int, int] = {c.TYPE_ID: c.PAYLOAD_LEN for c in FRAME_TYPES.values()}

# Named exports; the spec must declare each of these (a KeyError here is drift).
ReflexMode = ENUMS["ReflexMode"]
NakCode = ENUMS["NakCode"]
ConfigSource = ENUMS["ConfigSource"]
Status = FLAGS["Status"]
Errors = FLAGS["Errors"]
SetRefs = BY_NAME["SET_REFS"]
StateRequest = BY_NAME["STATE_REQUEST"]
Hold = BY_NAME["HOLD"]
Relax = BY_NAME["RELAX"]
Config = BY_NAME["CONFIG"]
ConfigRead = BY_NAME["CONFIG_READ"]
Version = BY_NAME["VERSION"]
Ping = BY_NAME["PING"]
Measurement = BY_NAME["MEASUREMENT"]
Ack = BY_NAME["ACK"]
Nak = BY_NAME["NAK"]
ConfigData = BY_NAME["CONFIG_DATA"]
VersionInfo = BY_NAME["VERSION_INFO"]
Pong = BY_NAME["PONG"]

NUM_LEGS: int = CONSTANTS["NUM_LEGS"]
JOINTS_PER_LEG: int = CONSTANTS["JOINTS_PER_LEG"]
NUM_SERVOS: int = CONSTANTS["NUM_SERVOS"]
PULSE_MIN_US: int = CONSTANTS["PULSE_MIN_US"]
PULSE_NEUTRAL_US: int = CONSTANTS["PULSE_NEUTRAL_US"]
PULSE_MAX_US: int = CONSTANTS["PULSE_MAX_US"]
PULSE_ABS_MIN_US: int = CONSTANTS["PULSE_ABS_MIN_US"]
PULSE_ABS_MAX_US: int = CONSTANTS["PULSE_ABS_MAX_US"]
WATCHDOG_DEFAULT_MS: int = CONSTANTS["WATCHDOG_DEFAULT_MS"]
ADC_MAX: int = CONSTANTS["ADC_MAX"]


def link_time_s(n_bytes: int) -> float:
    """Time n_bytes take on the wire at BAUD (8N1), back to back."""
    return n_bytes * BYTE_TIME_S


EXCHANGE_BYTES: int = SetRefs.SIZE + StateRequest.SIZE + Measurement.SIZE
EXCHANGE_TIME_S: float = link_time_s(EXCHANGE_BYTES)
MAX_EXCHANGE_RATE_HZ: float = 1.0 / EXCHANGE_TIME_S
