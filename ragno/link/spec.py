"""The serial link's spec, read once from ``schemas/serial_protocol.yaml``.

Its constants, enums and flags, each frame's field layout, the CRC and the schema's
identity. ``ragno.link.frames`` builds the frame classes from these; the firmware's C
header is generated from the same file by ``tools/codegen_serial.py``.
"""

from __future__ import annotations

import binascii
import dataclasses
import enum
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ragno import REPO

if TYPE_CHECKING:
    from ragno.link.frames import Frame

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


INT_TYPES = {  # type -> (struct code, size, lo, hi)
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
    _cls.__module__ = "ragno.link.protocol"


def _field_spec(raw: dict[str, Any], offset: int, where: str) -> FieldSpec:
    ftype = raw["type"]
    count = _resolve(raw.get("count"), CONSTANTS, where)
    if ftype == "bits":
        if not count:
            raise ValueError(f"{where}: bits needs a count")
        size, lo, hi = (count + 7) // 8, 0, 1
    elif ftype in INT_TYPES:
        _, esize, lo, hi = INT_TYPES[ftype]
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


def frame_specs() -> list[FrameSpec]:
    specs = []
    for raw in SPEC["frames"]:
        fields, off = [], 0
        for rf in raw["fields"]:
            fs = _field_spec(rf, off, f"{raw['name']}.{rf['name']}")
            fields.append(fs)
            off += fs.size
        for rule in raw.get("rules", []):
            if rule not in RULE_CHECKS:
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


RULE_CHECKS = {"limits_ordered": _rule_limits_ordered}
