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

from ragno.link.frames import (  # noqa: F401  (the public names live here)
    ADC_MAX,
    BY_NAME,
    EXCHANGE_BYTES,
    EXCHANGE_TIME_S,
    FRAME_SIZE,
    FRAME_SPECS,
    FRAME_TYPES,
    JOINTS_PER_LEG,
    MAX_EXCHANGE_RATE_HZ,
    MAX_FRAME_SIZE,
    NUM_LEGS,
    NUM_SERVOS,
    PAYLOAD_LEN,
    PULSE_ABS_MAX_US,
    PULSE_ABS_MIN_US,
    PULSE_MAX_US,
    PULSE_MIN_US,
    PULSE_NEUTRAL_US,
    WATCHDOG_DEFAULT_MS,
    Ack,
    Config,
    ConfigData,
    ConfigRead,
    ConfigSource,
    Errors,
    Frame,
    Hold,
    Measurement,
    Nak,
    NakCode,
    Ping,
    Pong,
    ReflexMode,
    Relax,
    SetRefs,
    StateRequest,
    Status,
    Version,
    VersionInfo,
    link_time_s,
)
from ragno.link.spec import (  # noqa: F401
    BAUD,
    BITS_PER_BYTE,
    BYTE_TIME_S,
    CONSTANTS,
    CRC_SIZE,
    ENUMS,
    FLAGS,
    HEADER_SIZE,
    OVERHEAD,
    PROTOCOL_VERSION,
    RULES,
    SCHEMA_CRC,
    SPEC,
    SPEC_PATH,
    SYNC,
    CrcError,
    FieldSpec,
    FrameSpec,
    LengthError,
    ProtocolError,
    UnknownTypeError,
    crc16,
)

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
            plen = PAYLOAD_LEN.get(buf[i + 2])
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
