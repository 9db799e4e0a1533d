"""Codec of the Ragno serial link (host <-> ATmega128 master), built from its spec.

Everything here is derived at import time from ``schemas/serial_protocol.yaml``, the
one declaration of the frame layout (the firmware's C header is generated from the
same file by ``codegen_serial``). Wire format and rules: ``docs/protocol.md``.

Frames
    One frozen, keyword-only dataclass per frame type; every one has a ``seq`` field
    (0..255, default 0) besides its payload fields::

        SetRefs(pulses_us=[1500] * 18, modes=[ReflexMode.STANCE] * 6, seq=7)
        StateRequest(seq=8)   Hold()   Relax()   ConfigRead()   Version()
        Config(offsets_us=..., min_us=..., max_us=..., watchdog_ms=250)
        Ping(token=0xC0FFEE)
        # master -> host
        Measurement(...)  Ack(order=...)  Nak(order=..., code=NakCode.BAD_VALUE)
        ConfigData(...)  VersionInfo(...)  Pong(token=...)

    Field values are checked and normalised when a frame is constructed: arrays
    become tuples of exactly the declared length, enum fields become ``IntEnum``
    members (``ReflexMode``, ``NakCode``, ``ConfigSource``), flag bytes ``IntFlag``
    (``Status``, ``Errors``), ``bits`` fields tuples of bool. Reals are rounded to
    the nearest integer (so ``pulses_us`` may come straight from a float
    conversion); NaN, infinities, bools-for-numbers, wrong lengths and values out of
    the type's or the spec's range raise ``ProtocolError`` before any byte exists.
    Class attributes: ``TYPE_ID``, ``NAME`` (spec name), ``SIZE`` (bytes on the
    wire), ``PAYLOAD_LEN``, ``REPLIES`` (classes the master may answer with).

Encoding and decoding
    ``encode(frame) -> bytes`` (also ``frame.encode()``): the complete frame.
    ``decode(data) -> Frame``: exactly one complete frame, else ``ProtocolError``.
    ``FrameParser``: streaming decoder for a byte stream with garbage in it::

        parser = FrameParser()
        for frame in parser.feed(serial_port.read(n)):
            ...
        parser.frames_ok, parser.crc_errors, parser.garbage_bytes,
        parser.length_errors, parser.type_errors, parser.value_errors,
        parser.counters() -> dict

    The parser is the same byte-wise state machine as the firmware's: it hunts for
    SYNC0 SYNC1, checks TYPE and LEN as soon as they arrive, and on any error drops
    only the first sync byte and rescans from the byte after it, so a frame hidden
    behind a truncated or corrupt one is still found. Every accepted frame
    re-encodes to exactly the bytes it came from. Results do not depend on how the
    stream is chunked. A CRC-valid frame whose fields are out of range is consumed
    and counted in ``value_errors`` (the firmware NAKs such an order instead).

Helpers
    ``crc16(data)`` (CRC-16/CCITT-FALSE), ``default_config()``,
    ``config_crc(cfg)`` and ``config_matches(sent, read_back)`` for checking a pushed
    CONFIG against its CONFIG_DATA, ``link_time_s(n_bytes)``.

Constants
    ``BAUD`` (115200), ``BITS_PER_BYTE`` (10, 8N1), ``BYTE_TIME_S``, ``SYNC``,
    ``HEADER_SIZE``, ``CRC_SIZE``, ``OVERHEAD``, ``MAX_FRAME_SIZE``,
    ``PROTOCOL_VERSION``, ``SCHEMA_CRC`` (compare with ``VersionInfo.schema_crc``),
    ``FRAME_SIZE`` (name -> bytes), ``FRAME_TYPES`` (type id -> class),
    ``CONSTANTS`` (the spec's constants, also module attributes such as
    ``NUM_SERVOS``, ``PULSE_MIN_US``), and the link budget of one control cycle:
    ``EXCHANGE_BYTES`` = SET_REFS + STATE_REQUEST + MEASUREMENT,
    ``EXCHANGE_TIME_S`` (those bytes one after the other at ``BAUD``),
    ``MAX_EXCHANGE_RATE_HZ``.
"""

from __future__ import annotations

import binascii
import dataclasses
import enum
import json
import math
import numbers
import struct
from collections.abc import Iterable
from pathlib import Path
from typing import Any, ClassVar

import yaml

from ragno import REPO

SPEC_PATH = REPO / "schemas" / "serial_protocol.yaml"


class ProtocolError(ValueError):
    """A frame or field value that the protocol does not allow."""


class CrcError(ProtocolError):
    """A complete frame whose CRC does not match."""


class LengthError(ProtocolError):
    """LEN (or the data's size) does not match the frame type."""


class UnknownTypeError(ProtocolError):
    """TYPE is not declared in the spec."""


def crc16(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xorout)."""
    # binascii.crc_hqx is exactly this CRC with a caller-given initial value, in C.
    return binascii.crc_hqx(bytes(data), crc)


# ---------------------------------------------------------------------------
# Spec loading

_INT_TYPES = {  # type -> (struct code, size, lo, hi)
    "u8": ("B", 1, 0, 0xFF),
    "u16": ("H", 2, 0, 0xFFFF),
    "i16": ("h", 2, -0x8000, 0x7FFF),
    "u32": ("I", 4, 0, 0xFFFFFFFF),
}


def _camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.lower().split("_"))


def _resolve(value: Any, constants: dict[str, int], where: str) -> int | None:
    """A count/min/max: an int, a constant name, or '-NAME'."""
    if value is None or isinstance(value, int):
        return value
    if isinstance(value, str):
        neg = value.startswith("-")
        key = value[1:] if neg else value
        if key in constants:
            return -constants[key] if neg else constants[key]
    raise ValueError(f"{SPEC_PATH.name}: {where}: cannot resolve {value!r}")


@dataclasses.dataclass
class FieldSpec:
    """One payload field as declared in the spec (resolved)."""

    name: str
    type: str
    count: int | None  # None = scalar
    offset: int
    size: int  # bytes on the wire, whole field
    lo: int
    hi: int
    enum: type[enum.IntEnum] | None = None
    flags: type[enum.IntFlag] | None = None
    flags_mask: int = 0
    unit: str | None = None
    doc: str = ""


@dataclasses.dataclass
class FrameSpec:
    """One frame type as declared in the spec (resolved)."""

    name: str
    id: int
    direction: str
    fields: list[FieldSpec]
    payload_len: int
    replies: list[str]
    rules: list[str]
    doc: str
    cls: type[Frame] | None = None

    @property
    def size(self) -> int:
        return HEADER_SIZE + self.payload_len + CRC_SIZE


def _load_spec(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ImportError(f"ragno.link.protocol: spec not found at {path}")
    with path.open(encoding="utf-8") as fh:
        return yaml.safe_load(fh)


SPEC: dict[str, Any] = _load_spec(SPEC_PATH)

if SPEC["crc"]["name"] != "CRC-16/CCITT-FALSE" or crc16(b"123456789") != SPEC["crc"]["check"]:
    raise ImportError("ragno.link.protocol: the spec's CRC is not the one implemented here")


def _layout(node: Any) -> Any:
    """The spec without its prose: what the schema CRC covers."""
    if isinstance(node, dict):
        return {k: _layout(v) for k, v in node.items() if k != "doc"}
    if isinstance(node, list):
        return [_layout(v) for v in node]
    return node


# The spec's identity: CRC-16 of its canonical JSON form (keys sorted, no spaces,
# every "doc" key removed so rewording a description changes nothing). The generator
# writes the same number into the firmware header and VERSION_INFO reports it.
SCHEMA_CRC: int = crc16(json.dumps(_layout(SPEC), sort_keys=True, separators=(",", ":")).encode())

PROTOCOL_VERSION: int = SPEC["protocol_version"]
BAUD: int = SPEC["baud"]
BITS_PER_BYTE: int = SPEC["bits_per_byte"]
BYTE_TIME_S: float = BITS_PER_BYTE / BAUD
SYNC: bytes = bytes(SPEC["sync"])
HEADER_SIZE = 5  # SYNC0 SYNC1 TYPE LEN SEQ
CRC_SIZE = 2
OVERHEAD = HEADER_SIZE + CRC_SIZE
CONSTANTS: dict[str, int] = dict(SPEC["constants"])
RULES: dict[str, str] = dict(SPEC.get("rules", {}))

ENUMS: dict[str, type[enum.IntEnum]] = {
    name: enum.IntEnum(name, {k: v["value"] for k, v in e["values"].items()})
    for name, e in SPEC["enums"].items()
}
FLAGS: dict[str, type[enum.IntFlag]] = {
    name: enum.IntFlag(name, {k: 1 << v["bit"] for k, v in f["bits"].items()})
    for name, f in SPEC["flags"].items()
}
for _name, _cls in (*ENUMS.items(), *FLAGS.items()):
    _cls.__doc__ = (SPEC["enums"].get(_name) or SPEC["flags"][_name])["doc"]
    _cls.__module__ = __name__


def _field_spec(raw: dict[str, Any], offset: int, where: str) -> FieldSpec:
    ftype = raw["type"]
    count = _resolve(raw.get("count"), CONSTANTS, where)
    if ftype == "bits":
        if not count:
            raise ValueError(f"{where}: bits needs a count")
        size, lo, hi = (count + 7) // 8, 0, 1
    elif ftype in _INT_TYPES:
        _, esize, lo, hi = _INT_TYPES[ftype]
        size = esize * (count or 1)
    else:
        raise ValueError(f"{where}: unknown type {ftype!r}")
    smin = _resolve(raw.get("min"), CONSTANTS, where)
    smax = _resolve(raw.get("max"), CONSTANTS, where)
    lo = lo if smin is None else max(lo, smin)
    hi = hi if smax is None else min(hi, smax)
    fs = FieldSpec(
        raw["name"],
        ftype,
        count,
        offset,
        size,
        lo,
        hi,
        unit=raw.get("unit"),
        doc=str(raw.get("doc", "")),
    )
    if "enum" in raw:
        fs.enum = ENUMS[raw["enum"]]
    if "flags" in raw:
        fs.flags = FLAGS[raw["flags"]]
        fs.flags_mask = sum(int(m) for m in fs.flags)
    return fs


def _frame_specs() -> list[FrameSpec]:
    specs = []
    for raw in SPEC["frames"]:
        fields, off = [], 0
        for rf in raw["fields"]:
            fs = _field_spec(rf, off, f"{raw['name']}.{rf['name']}")
            fields.append(fs)
            off += fs.size
        for rule in raw.get("rules", []):
            if rule not in _RULE_CHECKS:
                raise ImportError(f"ragno.link.protocol: rule {rule!r} not implemented")
        specs.append(
            FrameSpec(
                raw["name"],
                raw["id"],
                raw["direction"],
                fields,
                off,
                list(raw.get("replies", [])),
                list(raw.get("rules", [])),
                str(raw.get("doc", "")),
            )
        )
    return specs


def _rule_limits_ordered(frame: Frame) -> None:
    for i, (lo, hi) in enumerate(zip(frame.min_us, frame.max_us, strict=True)):  # type: ignore[attr-defined]
        if lo > hi:
            raise ProtocolError(f"{type(frame).__name__}: min_us[{i}]={lo} > max_us[{i}]={hi}")


_RULE_CHECKS = {"limits_ordered": _rule_limits_ordered}


# ---------------------------------------------------------------------------
# Field normalisation (shared by construction and decoding)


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


# ---------------------------------------------------------------------------
# Frame classes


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
            _RULE_CHECKS[rule](self)

    def payload(self) -> bytes:
        """The payload bytes (without header and CRC)."""
        out = bytearray()
        for fs in self.SPEC.fields:
            value = getattr(self, fs.name)
            if fs.type == "bits":
                packed = sum(1 << i for i, b in enumerate(value) if b)
                out += packed.to_bytes(fs.size, "little")
            else:
                code = _INT_TYPES[fs.type][0]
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
                code = _INT_TYPES[fs.type][0]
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
            "__module__": __name__,
        },
    )
    fspec.cls = cls
    return cls


FRAME_SPECS: list[FrameSpec] = _frame_specs()
FRAME_TYPES: dict[int, type[Frame]] = {fs.id: _make_class(fs) for fs in FRAME_SPECS}
_BY_NAME: dict[str, type[Frame]] = {c.NAME: c for c in FRAME_TYPES.values()}
for _cls in FRAME_TYPES.values():
    _cls.REPLIES = tuple(_BY_NAME[n] for n in _cls.SPEC.replies)
FRAME_SIZE: dict[str, int] = {c.NAME: c.SIZE for c in FRAME_TYPES.values()}
MAX_FRAME_SIZE: int = max(FRAME_SIZE.values())
_PAYLOAD_LEN: dict[int, int] = {c.TYPE_ID: c.PAYLOAD_LEN for c in FRAME_TYPES.values()}

# Named exports; the spec must declare each of these (a KeyError here is drift).
ReflexMode = ENUMS["ReflexMode"]
NakCode = ENUMS["NakCode"]
ConfigSource = ENUMS["ConfigSource"]
Status = FLAGS["Status"]
Errors = FLAGS["Errors"]
SetRefs = _BY_NAME["SET_REFS"]
StateRequest = _BY_NAME["STATE_REQUEST"]
Hold = _BY_NAME["HOLD"]
Relax = _BY_NAME["RELAX"]
Config = _BY_NAME["CONFIG"]
ConfigRead = _BY_NAME["CONFIG_READ"]
Version = _BY_NAME["VERSION"]
Ping = _BY_NAME["PING"]
Measurement = _BY_NAME["MEASUREMENT"]
Ack = _BY_NAME["ACK"]
Nak = _BY_NAME["NAK"]
ConfigData = _BY_NAME["CONFIG_DATA"]
VersionInfo = _BY_NAME["VERSION_INFO"]
Pong = _BY_NAME["PONG"]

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


# ---------------------------------------------------------------------------
# Encode / decode


def encode(frame: Frame) -> bytes:
    """The wire bytes of a frame (fields were validated when it was built)."""
    if not isinstance(frame, Frame):
        raise ProtocolError(f"encode: {frame!r} is not a serial_protocol frame")
    return frame.encode()


def decode(data: bytes | bytearray | memoryview) -> Frame:
    """Decode exactly one complete frame; raises ProtocolError (or a subclass)."""
    data = bytes(data)
    if len(data) < OVERHEAD:
        raise LengthError(f"decode: {len(data)} bytes is shorter than any frame ({OVERHEAD})")
    if data[:2] != SYNC:
        raise ProtocolError(f"decode: bad sync {data[:2].hex()} (expected {SYNC.hex()})")
    cls = FRAME_TYPES.get(data[2])
    if cls is None:
        raise UnknownTypeError(f"decode: unknown frame type 0x{data[2]:02X}")
    if data[3] != cls.PAYLOAD_LEN or len(data) != cls.SIZE:
        raise LengthError(
            f"decode: {cls.NAME} has LEN {data[3]} and {len(data)} bytes, "
            f"expected {cls.PAYLOAD_LEN} and {cls.SIZE}"
        )
    got, want = int.from_bytes(data[-2:], "little"), crc16(data[2:-2])
    if got != want:
        raise CrcError(f"decode: {cls.NAME} CRC 0x{got:04X}, computed 0x{want:04X}")
    return cls.from_payload(data[HEADER_SIZE:-CRC_SIZE], seq=data[4])


class FrameParser:
    """Streaming frame decoder with resynchronisation (see the module docstring)."""

    _COUNTERS = (
        "frames_ok",
        "crc_errors",
        "garbage_bytes",
        "length_errors",
        "type_errors",
        "value_errors",
    )

    def __init__(self) -> None:
        self._buf = bytearray()
        self.reset_counters()

    def reset_counters(self) -> None:
        self.frames_ok = 0  # frames returned by feed
        self.crc_errors = 0  # complete candidate frames with a bad CRC
        self.garbage_bytes = 0  # bytes dropped while hunting for a frame
        self.length_errors = 0  # known TYPE with the wrong LEN
        self.type_errors = 0  # SYNC0 SYNC1 followed by an undeclared TYPE
        self.value_errors = 0  # CRC-valid frames with out-of-range fields (dropped)

    def reset(self) -> None:
        """Drop buffered bytes (counters are kept)."""
        self._buf.clear()

    @property
    def pending(self) -> int:
        """Bytes buffered as the start of a possible frame."""
        return len(self._buf)

    def counters(self) -> dict[str, int]:
        return {name: getattr(self, name) for name in self._COUNTERS}

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        """Add bytes from the link; return the frames completed by them, in order."""
        buf = self._buf
        buf += data
        out: list[Frame] = []
        s0, s1 = SYNC[0], SYNC[1]
        i, n = 0, len(buf)
        while i < n:
            if buf[i] != s0:
                j = buf.find(s0, i + 1)
                j = n if j < 0 else j
                self.garbage_bytes += j - i
                i = j
                continue
            # From here every rejection drops this SYNC0 only and rescans after it.
            if n - i < 2:
                break
            if buf[i + 1] != s1:
                self._drop_sync(None)
                i += 1
                continue
            if n - i < 3:
                break
            plen = _PAYLOAD_LEN.get(buf[i + 2])
            if plen is None:
                self._drop_sync("type_errors")
                i += 1
                continue
            if n - i < 4:
                break
            if buf[i + 3] != plen:
                self._drop_sync("length_errors")
                i += 1
                continue
            size = plen + OVERHEAD
            if n - i < size:
                break
            end = i + size
            if crc16(buf[i + 2 : end - 2]) != buf[end - 2] | buf[end - 1] << 8:
                self._drop_sync("crc_errors")
                i += 1
                continue
            cls = FRAME_TYPES[buf[i + 2]]
            try:
                out.append(
                    cls.from_payload(bytes(buf[i + HEADER_SIZE : end - CRC_SIZE]), seq=buf[i + 4])
                )
                self.frames_ok += 1
            except ProtocolError:
                self.value_errors += 1
            i = end
        del buf[:i]
        return out

    def _drop_sync(self, counter: str | None) -> None:
        self.garbage_bytes += 1
        if counter is not None:
            setattr(self, counter, getattr(self, counter) + 1)


# ---------------------------------------------------------------------------
# Configuration helpers

_CONFIG_FIELDS = [fs.name for fs in Config.SPEC.fields]


def default_config(seq: int = 0) -> Frame:
    """The firmware's built-in configuration as a CONFIG frame."""
    return Config(
        offsets_us=[0] * NUM_SERVOS,
        min_us=[PULSE_MIN_US] * NUM_SERVOS,
        max_us=[PULSE_MAX_US] * NUM_SERVOS,
        watchdog_ms=WATCHDOG_DEFAULT_MS,
        seq=seq,
    )


def config_crc(cfg: Frame) -> int:
    """CRC-16 of the configuration fields of a Config or ConfigData in wire form."""
    if not isinstance(cfg, (Config, ConfigData)):
        raise ProtocolError(f"config_crc: {cfg!r} is neither Config nor ConfigData")
    values = {name: getattr(cfg, name) for name in _CONFIG_FIELDS}
    return crc16(Config(**values).payload())


def config_matches(sent: Frame, read_back: Frame) -> bool:
    """True when a CONFIG_DATA holds exactly the sent CONFIG and its CRC agrees."""
    return all(
        getattr(sent, n) == getattr(read_back, n) for n in _CONFIG_FIELDS
    ) and read_back.config_crc == config_crc(sent)  # type: ignore[attr-defined]


__all__ = [
    "ADC_MAX",
    "BAUD",
    "BITS_PER_BYTE",
    "BYTE_TIME_S",
    "CONSTANTS",
    "CRC_SIZE",
    "EXCHANGE_BYTES",
    "EXCHANGE_TIME_S",
    "FRAME_SIZE",
    "FRAME_TYPES",
    "HEADER_SIZE",
    "MAX_EXCHANGE_RATE_HZ",
    "MAX_FRAME_SIZE",
    "NUM_LEGS",
    "NUM_SERVOS",
    "OVERHEAD",
    "PROTOCOL_VERSION",
    "SCHEMA_CRC",
    "SYNC",
    "Ack",
    "Config",
    "ConfigData",
    "ConfigRead",
    "ConfigSource",
    "CrcError",
    "Errors",
    "Frame",
    "FrameParser",
    "Hold",
    "LengthError",
    "Measurement",
    "Nak",
    "NakCode",
    "Ping",
    "Pong",
    "ProtocolError",
    "ReflexMode",
    "Relax",
    "SetRefs",
    "StateRequest",
    "Status",
    "UnknownTypeError",
    "Version",
    "VersionInfo",
    "config_crc",
    "config_matches",
    "crc16",
    "decode",
    "default_config",
    "encode",
    "link_time_s",
]
