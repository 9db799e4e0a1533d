"""The Python serial codec: shared vectors, resync after garbage, field checks, drift."""

from __future__ import annotations

import importlib.util
import json
import math
import random
import subprocess
import sys
from pathlib import Path

import codegen_serial
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ragno.link import protocol as sp
from ragno.link import spec as spec_module

REPO = Path(__file__).resolve().parent.parent
VECTORS = REPO / "tests" / "vectors" / "serial"
FRAMES = json.loads((VECTORS / "frames.json").read_text())
STREAMS = json.loads((VECTORS / "streams.json").read_text())


def _bitwise_crc16(data: bytes) -> int:
    """Textbook CRC-16/CCITT-FALSE, independent of the codec's implementation."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def _plain(value):
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value if isinstance(value, bool) else int(value)


# ---- spec, CRC, constants ---------------------------------------------------------


def test_crc_is_ccitt_false():
    assert sp.crc16(b"123456789") == 0x29B1 == _bitwise_crc16(b"123456789")
    rng = random.Random(1)
    for _ in range(50):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(120)))
        assert sp.crc16(data) == _bitwise_crc16(data)


def test_frame_sizes_and_link_budget():
    assert sp.BAUD == 115200 and sp.BITS_PER_BYTE == 10
    assert sp.FRAME_SIZE == {
        "SET_REFS": 49,
        "STATE_REQUEST": 7,
        "HOLD": 7,
        "RELAX": 7,
        "CONFIG": 117,
        "CONFIG_READ": 7,
        "VERSION": 7,
        "PING": 11,
        "MEASUREMENT": 55,
        "ACK": 8,
        "NAK": 9,
        "CONFIG_DATA": 120,
        "VERSION_INFO": 13,
        "PONG": 11,
    }
    assert sp.MAX_FRAME_SIZE == 120
    assert sp.EXCHANGE_BYTES == 49 + 7 + 55
    assert sp.EXCHANGE_TIME_S == pytest.approx(111 * 10 / 115200)
    assert sp.MAX_EXCHANGE_RATE_HZ == pytest.approx(1 / sp.EXCHANGE_TIME_S)
    assert sp.link_time_s(sp.SetRefs.SIZE) == pytest.approx(49 / 11520)
    assert sp.SetRefs.REPLIES == (sp.Nak,) and sp.StateRequest.REPLIES == (sp.Measurement,)
    assert sp.Measurement.REPLIES == ()


def test_every_spec_frame_is_exported_and_documented():
    for cls in sp.FRAME_TYPES.values():
        assert getattr(sp, cls.__name__) is cls
        assert cls.__name__ in sp.__doc__
        assert cls.NAME in cls.__doc__
    assert {c.TYPE_ID >= 0x80 for c in sp.FRAME_TYPES.values()} == {True, False}
    for cls in sp.FRAME_TYPES.values():
        assert (cls.TYPE_ID >= 0x80) == (cls.SPEC.direction == "master_to_host")


def test_generated_header_and_docs_match_the_spec():
    assert codegen_serial.main(["--check"]) == 0
    header = codegen_serial.header()
    assert f"#define RP_SCHEMA_CRC 0x{sp.SCHEMA_CRC:04X}u" in header
    for cls in sp.FRAME_TYPES.values():
        assert f"#define RP_T_{cls.NAME} 0x{cls.TYPE_ID:02X}u" in header
        assert f"### {cls.NAME} (0x{cls.TYPE_ID:02X})" in (REPO / "docs/protocol.md").read_text()


def test_schema_crc_ignores_prose_only():
    spec = json.loads(json.dumps(sp.SPEC))
    spec["frames"][0]["doc"] = "reworded"
    assert spec_module._layout(spec) == spec_module._layout(sp.SPEC)
    spec["frames"][0]["id"] = 0x20
    assert spec_module._layout(spec) != spec_module._layout(sp.SPEC)


# ---- shared vectors ------------------------------------------------------------------


def test_vectors_are_for_this_spec():
    assert FRAMES["schema_crc"] == STREAMS["schema_crc"] == f"0x{sp.SCHEMA_CRC:04X}"
    assert {v["type"] for v in FRAMES["frames"]} == set(sp.FRAME_SIZE)


@pytest.mark.parametrize("vec", FRAMES["frames"], ids=lambda v: v["name"])
def test_vector_encodes_and_decodes(vec):
    cls = sp.BY_NAME[vec["type"]]
    frame = cls(seq=vec["seq"], **vec["fields"])
    raw = bytes.fromhex(vec["hex"])
    assert sp.encode(frame) == raw
    back = sp.decode(raw)
    assert back == frame
    assert {k: _plain(getattr(back, k)) for k in vec["fields"]} == vec["fields"]
    assert sp.crc16(raw[2:-2]) == int.from_bytes(raw[-2:], "little")


@pytest.mark.parametrize("vec", FRAMES["rejected_orders"], ids=lambda v: v["name"])
def test_rejected_orders_do_not_decode(vec):
    raw = bytes.fromhex(vec["hex"])
    if vec.get("python_valid"):
        assert sp.decode(raw).TYPE_ID == vec["nak_order"]
        return
    with pytest.raises(sp.ProtocolError):
        sp.decode(raw)
    p = sp.FrameParser()
    assert p.feed(raw) == [] and p.value_errors == 1 and p.garbage_bytes == 0


@pytest.mark.parametrize("vec", STREAMS["streams"], ids=lambda v: v["name"])
def test_stream_vectors_resync_like_the_firmware(vec):
    data = bytes.fromhex(vec["hex"])
    want = [bytes.fromhex(h) for h in vec["frames"]]
    rng = random.Random(vec["name"])
    cuts = sorted(rng.sample(range(1, len(data)), min(8, len(data) - 1)))
    for chunks in (
        [data],
        [data[i : i + 1] for i in range(len(data))],
        [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True)],
    ):
        p = sp.FrameParser()
        got = [f.encode() for c in chunks for f in p.feed(c)]
        assert got == want
        counters = p.counters()
        assert counters.pop("value_errors") == 0
        assert counters == vec["counters"]
        assert p.pending == vec["pending"]


# ---- resync properties --------------------------------------------------------------

_frames = st.sampled_from([bytes.fromhex(v["hex"]) for v in FRAMES["frames"]])
_no_sync = st.binary(max_size=80).map(lambda b: b.replace(sp.SYNC[:1], b"\x00"))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(_no_sync, _frames), max_size=8), _no_sync)
def test_every_frame_survives_garbage_without_syncs(parts, tail):
    stream = b"".join(g + f for g, f in parts) + tail
    p = sp.FrameParser()
    assert [f.encode() for f in p.feed(stream)] == [f for _, f in parts]
    assert p.garbage_bytes == sum(len(g) for g, _ in parts) + len(tail)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.one_of(_frames, st.binary(max_size=40), _frames.map(lambda f: f[: len(f) // 2])),
        max_size=10,
    )
)
def test_accepted_frames_are_exact_input_bytes(parts):
    stream = b"".join(parts)
    p = sp.FrameParser()
    frames = p.feed(stream)
    pos = 0
    for f in frames:
        raw = f.encode()
        at = stream.find(raw, pos)
        assert at >= 0
        pos = at + len(raw)
    assert sum(len(f.encode()) for f in frames) + p.garbage_bytes + p.pending == len(stream)
    assert p.pending < sp.MAX_FRAME_SIZE


@settings(max_examples=100, deadline=None)
@given(_frames, st.integers(0, 10_000), st.integers(0, 7))
def test_a_single_bit_flip_is_never_accepted(raw, pos, bit):
    bad = bytearray(raw)
    bad[pos % len(raw)] ^= 1 << bit
    p = sp.FrameParser()
    assert p.feed(bytes(bad) + raw) == [sp.decode(raw)]
    assert p.crc_errors + p.length_errors + p.type_errors + p.garbage_bytes >= 1


# ---- field checks before any byte exists --------------------------------------------


def _refs(**over):
    kw = {"pulses_us": [1500] * 18, "modes": [sp.ReflexMode.STANCE] * 6, "seq": 1}
    kw.update(over)
    return kw


@pytest.mark.parametrize(
    "over, message",
    [
        ({"pulses_us": [1500] * 17 + [70000]}, "pulses_us[17]: 70000 is outside 0..65535"),
        ({"pulses_us": [-1] + [1500] * 17}, "outside 0..65535"),
        ({"pulses_us": [math.nan] + [1500] * 17}, "pulses_us[0]: nan is not a finite number"),
        ({"pulses_us": [math.inf] * 18}, "not a finite number"),
        ({"pulses_us": [True] * 18}, "is not a number"),
        ({"pulses_us": ["1500"] * 18}, "is not a number"),
        ({"pulses_us": [1500] * 17}, "expected 18 values, got 17"),
        ({"pulses_us": 1500}, "expected a sequence of 18 values"),
        ({"modes": [0, 1, 2, 3, 0, 0]}, "modes[3]: 3 is not a ReflexMode"),
        ({"seq": 256}, "seq: 256 is not an integer in 0..255"),
        ({"seq": 1.5}, "seq"),
    ],
)
def test_set_refs_bad_values_raise(over, message):
    with pytest.raises(sp.ProtocolError, match=message.replace("[", r"\[").replace("]", r"\]")):
        sp.SetRefs(**_refs(**over))


def test_protocol_error_is_a_value_error_and_names_the_field():
    with pytest.raises(ValueError, match=r"SetRefs\.pulses_us\[2\]"):
        sp.SetRefs(**_refs(pulses_us=[1500, 1500, float("nan")] + [1500] * 15))
    with pytest.raises(sp.ProtocolError, match="is not a serial_protocol frame"):
        sp.encode(b"\xa5\x5a")


def test_reals_and_numpy_are_accepted_and_normalised():
    f = sp.SetRefs(**_refs(pulses_us=np.full(18, 1499.6), modes=np.array([0, 1, 2, 0, 1, 2])))
    assert f.pulses_us == (1500,) * 18 and isinstance(f.pulses_us, tuple)
    assert f.modes[1] is sp.ReflexMode.SWING
    m = sp.Measurement(
        pots=np.arange(18),
        foot_switches=np.array([True, False] * 3),
        accel_x=np.uint16(5),
        accel_y=0,
        gyro=1023,
        blocked=[0] * 6,
        leg_faults=[False] * 6,
        status=sp.Status.HOLD,
        errors=0,
        refs_seq=1,
    )
    assert m.foot_switches == (True, False) * 3 and m.errors == sp.Errors(0)
    assert sp.decode(m.encode()) == m


def test_ranges_flags_and_rules_from_the_spec():
    with pytest.raises(sp.ProtocolError, match="outside 0..1023"):
        sp.Measurement(
            pots=[1024] * 18,
            foot_switches=[0] * 6,
            accel_x=0,
            accel_y=0,
            gyro=0,
            blocked=[0] * 6,
            leg_faults=[0] * 6,
            status=0,
            errors=0,
            refs_seq=0,
        )
    with pytest.raises(sp.ProtocolError, match="reserved Status bits"):
        sp.Measurement(
            pots=[0] * 18,
            foot_switches=[0] * 6,
            accel_x=0,
            accel_y=0,
            gyro=0,
            blocked=[0] * 6,
            leg_faults=[0] * 6,
            status=0x40,
            errors=0,
            refs_seq=0,
        )
    with pytest.raises(sp.ProtocolError, match="is not a bool"):
        sp.Measurement(
            pots=[0] * 18,
            foot_switches=[2] * 6,
            accel_x=0,
            accel_y=0,
            gyro=0,
            blocked=[0] * 6,
            leg_faults=[0] * 6,
            status=0,
            errors=0,
            refs_seq=0,
        )
    cfg = sp.default_config()
    with pytest.raises(sp.ProtocolError, match=r"min_us\[4\]=2200 > max_us\[4\]=2100"):
        sp.Config(
            offsets_us=cfg.offsets_us,
            max_us=cfg.max_us,
            watchdog_ms=250,
            min_us=[900] * 4 + [2200] + [900] * 13,
        )
    with pytest.raises(sp.ProtocolError, match="outside 20..10000"):
        sp.Config(offsets_us=cfg.offsets_us, min_us=cfg.min_us, max_us=cfg.max_us, watchdog_ms=5)
    with pytest.raises(sp.ProtocolError, match="outside -400..400"):
        sp.Config(offsets_us=[401] * 18, min_us=cfg.min_us, max_us=cfg.max_us, watchdog_ms=20)


def test_decode_rejects_with_typed_errors():
    raw = sp.Ping(token=7, seq=3).encode()
    with pytest.raises(sp.CrcError):
        sp.decode(raw[:-1] + bytes([raw[-1] ^ 1]))
    with pytest.raises(sp.LengthError):
        sp.decode(raw[:-1])
    with pytest.raises(sp.UnknownTypeError):
        sp.decode(raw[:2] + b"\x7f" + raw[3:])
    with pytest.raises(sp.ProtocolError, match="bad sync"):
        sp.decode(b"\x00" + raw[1:])
    bits = bytearray(
        sp.Measurement(
            pots=[0] * 18,
            foot_switches=[0] * 6,
            accel_x=0,
            accel_y=0,
            gyro=0,
            blocked=[0] * 6,
            leg_faults=[0] * 6,
            status=0,
            errors=0,
            refs_seq=0,
        ).encode()
    )
    bits[5 + 36] = 0x40  # foot_switches bit 6 is unused
    bits[-2:] = sp.crc16(bytes(bits[2:-2])).to_bytes(2, "little")
    with pytest.raises(sp.ProtocolError, match="unused bits"):
        sp.decode(bytes(bits))


def test_config_read_back_check():
    cfg = sp.Config(
        offsets_us=list(range(-9, 9)), min_us=[800] * 18, max_us=[2200] * 18, watchdog_ms=100, seq=4
    )
    data = sp.ConfigData(
        offsets_us=cfg.offsets_us,
        min_us=cfg.min_us,
        max_us=cfg.max_us,
        watchdog_ms=100,
        config_crc=sp.config_crc(cfg),
        source=sp.ConfigSource.HOST,
    )
    assert sp.config_crc(cfg) == sp.crc16(cfg.payload()) == sp.config_crc(data)
    assert sp.config_matches(cfg, data)
    stale = sp.ConfigData(
        offsets_us=cfg.offsets_us,
        min_us=cfg.min_us,
        max_us=cfg.max_us,
        watchdog_ms=100,
        config_crc=sp.config_crc(cfg) ^ 1,
        source=1,
    )
    assert not sp.config_matches(cfg, stale)
    assert sp.default_config().min_us == (sp.PULSE_MIN_US,) * 18


# ---- bounded fuzzing -----------------------------------------------------------------


@pytest.mark.slow
def test_atheris_fuzz_bounded(tmp_path):
    # atheris is in requirements-dev.txt: its absence is a set-up failure, not a skip.
    assert importlib.util.find_spec("atheris") is not None, "atheris missing: make dev"
    seeds = tmp_path / "seeds"
    seeds.mkdir()
    for i, v in enumerate(FRAMES["frames"] + STREAMS["streams"]):
        (seeds / f"s{i}").write_bytes(bytes.fromhex(v["hex"]))
    proc = subprocess.run(
        [
            sys.executable,
            str(REPO / "tests/fuzz/fuzz_serial_protocol.py"),
            "-max_total_time=8",
            "-max_len=512",
            "-timeout=10",
            f"-artifact_prefix={tmp_path}/",
            str(seeds),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Done" in proc.stderr
