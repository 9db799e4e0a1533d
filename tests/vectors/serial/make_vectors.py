"""Regenerate the shared serial-link test vectors (frames.json, streams.json).

    .venv/bin/python tests/vectors/serial/make_vectors.py

The files are checked in and are the contract both codecs are tested against: the
Python tests decode/encode them and the firmware's host tests (via
firmware/tools/vectors2c.py) must produce the same bytes, frames and parser
counters. Regenerate only when the protocol changes on purpose, and review the diff.
Every stream's expected frames are stated here by construction; the generator
refuses to write a file where the Python parser disagrees with that intent.
"""

from __future__ import annotations

import json
import random
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))

from ragno.link import protocol as sp  # noqa: E402

RNG = random.Random(20080601)  # fixed: the vectors must not change between runs


def _jsonable(value):
    if isinstance(value, tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, bool):
        return value
    return int(value)


def frame_vector(name: str, frame: sp.Frame) -> dict:
    fields = {fs.name: _jsonable(getattr(frame, fs.name)) for fs in frame.SPEC.fields}
    return {
        "name": name,
        "type": frame.NAME,
        "seq": frame.seq,
        "fields": fields,
        "hex": frame.encode().hex(),
    }


def frames() -> list[tuple[str, sp.Frame]]:
    pulses = [900 + 70 * i for i in range(18)]
    cfg = sp.Config(
        offsets_us=[-400 + 47 * i for i in range(18)],
        min_us=[500 + 10 * i for i in range(18)],
        max_us=[2500 - 10 * i for i in range(18)],
        watchdog_ms=10000,
        seq=11,
    )
    cfg_min = sp.Config(
        offsets_us=[400] * 18, min_us=[1500] * 18, max_us=[1500] * 18, watchdog_ms=20, seq=12
    )
    data = sp.ConfigData(
        offsets_us=cfg.offsets_us,
        min_us=cfg.min_us,
        max_us=cfg.max_us,
        watchdog_ms=cfg.watchdog_ms,
        config_crc=sp.config_crc(cfg),
        source=sp.ConfigSource.HOST,
        seq=13,
    )
    dflt = sp.default_config(seq=14)
    return [
        ("set_refs_neutral", sp.SetRefs(pulses_us=[1500] * 18, modes=[0] * 6, seq=0)),
        ("set_refs_modes", sp.SetRefs(pulses_us=pulses, modes=[0, 1, 2, 1, 0, 2], seq=1)),
        ("set_refs_extremes", sp.SetRefs(pulses_us=[0, 65535] * 9, modes=[2] * 6, seq=255)),
        ("state_request", sp.StateRequest(seq=2)),
        ("hold", sp.Hold(seq=3)),
        ("relax", sp.Relax(seq=4)),
        ("config", cfg),
        ("config_tight", cfg_min),
        ("config_default", dflt),
        ("config_read", sp.ConfigRead(seq=5)),
        ("version", sp.Version(seq=6)),
        ("ping_zero", sp.Ping(token=0, seq=7)),
        ("ping_syncs", sp.Ping(token=0x5AA55AA5, seq=0xA5)),
        (
            "measurement",
            sp.Measurement(
                pots=[512 + 3 * i for i in range(18)],
                foot_switches=[1, 0, 1, 0, 0, 1],
                accel_x=498,
                accel_y=530,
                gyro=511,
                blocked=[0, 0, 1, 0, 0, 0],
                leg_faults=[0] * 6,
                status=sp.Status.CONFIG_DEFAULT,
                errors=sp.Errors.CLAMPED,
                refs_seq=1,
                seq=2,
            ),
        ),
        (
            "measurement_extremes",
            sp.Measurement(
                pots=[1023, 0] * 9,
                foot_switches=[1] * 6,
                accel_x=1023,
                accel_y=0,
                gyro=1023,
                blocked=[1] * 6,
                leg_faults=[1] * 6,
                status=sp.Status(0x3F),
                errors=sp.Errors(0xFF),
                refs_seq=255,
                seq=255,
            ),
        ),
        ("ack_hold", sp.Ack(order=sp.Hold.TYPE_ID, seq=3)),
        ("nak_set_refs", sp.Nak(order=sp.SetRefs.TYPE_ID, code=sp.NakCode.BAD_VALUE, seq=9)),
        ("nak_busy", sp.Nak(order=sp.Config.TYPE_ID, code=sp.NakCode.BUSY, seq=10)),
        ("config_data", data),
        (
            "version_info",
            sp.VersionInfo(
                protocol=sp.PROTOCOL_VERSION,
                fw_major=0,
                fw_minor=1,
                fw_patch=0,
                schema_crc=sp.SCHEMA_CRC,
                seq=6,
            ),
        ),
        ("pong", sp.Pong(token=0xDEADBEEF, seq=7)),
    ]


def _garbage(n: int, allow_sync: bool = True) -> bytes:
    out = bytes(RNG.randrange(256) for _ in range(n))
    return out if allow_sync else out.replace(sp.SYNC[:1], b"\x00")


def _flip(data: bytes, index: int, mask: int = 0x01) -> bytes:
    b = bytearray(data)
    b[index] ^= mask
    return bytes(b)


def streams(fr: dict[str, sp.Frame]) -> list[dict]:
    e = {k: v.encode() for k, v in fr.items()}
    sr, ping, refs, meas = (
        e["state_request"],
        e["ping_syncs"],
        e["set_refs_modes"],
        e["measurement"],
    )
    cases: list[tuple[str, str, list[bytes], list[bytes]]] = [
        ("back_to_back", "three frames, nothing between", [sr, refs, meas], [sr, refs, meas]),
        (
            "leading_garbage",
            "random bytes without SYNC0, then a frame",
            [_garbage(40, allow_sync=False), refs],
            [refs],
        ),
        (
            "fake_syncs",
            "SYNC0 alone, SYNC0 SYNC1 + unknown TYPE, + wrong LEN, between frames",
            [b"\xa5\x00", sr, b"\xa5\x5a\xff", sr, b"\xa5\x5a\x10\x07", ping, b"\xa5", b"\xa5\xa5"],
            [sr, sr, ping],
        ),
        (
            "truncated_then_frames",
            "a SET_REFS cut after 25 bytes hides two short frames and "
            "half of the next SET_REFS: found on rescan",
            [refs[:25], ping, sr, refs],
            [ping, sr, refs],
        ),
        (
            "bad_crc_then_frame",
            "CRC bit flipped, then the same frame intact",
            [_flip(meas, len(meas) - 1), meas],
            [meas],
        ),
        (
            "bad_payload_then_frame",
            "payload bit flipped, then a good frame",
            [_flip(refs, 10, 0x80), sr],
            [sr],
        ),
        (
            "bad_type_byte",
            "TYPE changed to another declared type (LEN then mismatches)",
            [_flip(refs, 2, 0x01), sr],
            [sr],
        ),
        (
            "syncs_in_payload",
            "truncated frame whose rescan walks through a payload holding SYNC0 SYNC1",
            [ping[:9], ping, sr],
            [ping, sr],
        ),
        (
            "zeros_and_ones",
            "a dead line (0x00) and an idle one (0xFF) around frames",
            [b"\x00" * 30, sr, b"\xff" * 30, ping, b"\x00" * 3],
            [sr, ping],
        ),
        (
            "every_type",
            "one frame of every declared type",
            list(dict.fromkeys(e[k] for k in e)),
            list(dict.fromkeys(e[k] for k in e)),
        ),
    ]
    # Long noisy stream: frames separated by random garbage (with syncs in it).
    parts, expect = [], []
    for i in range(12):
        parts.append(_garbage(RNG.randrange(0, 60)))
        f = list(e.values())[i % len(e)]
        parts.append(f)
        expect.append(f)
    parts.append(_garbage(20))
    cases.append(("noise", "12 frames in random garbage that contains sync bytes", parts, expect))
    # Dropped bytes: each frame loses one byte somewhere; only intact ones survive.
    parts, expect = [], []
    for i, f in enumerate([refs, sr, meas, ping, e["config"], sr]):
        if i % 2 == 0:
            cut = RNG.randrange(len(f))
            parts.append(f[:cut] + f[cut + 1 :])
        else:
            parts.append(f)
            expect.append(f)
    cases.append(("dropped_bytes", "every other frame lost one byte in transit", parts, expect))

    out = []
    for name, doc, parts, expect in cases:
        stream = b"".join(parts)
        parser = sp.FrameParser()
        got = [f.encode() for f in parser.feed(stream)]
        if got != expect:
            raise SystemExit(
                f"make_vectors: stream {name}: parser gave {len(got)} frames, "
                f"intended {len(expect)}"
            )
        counters = parser.counters()
        del counters["value_errors"]  # a C-side notion does not exist; always 0 here
        out.append(
            {
                "name": name,
                "doc": doc,
                "hex": stream.hex(),
                "frames": [f.hex() for f in expect],
                "counters": counters,
                "pending": parser.pending,
            }
        )
    return out


def rejected_orders() -> list[dict]:
    """CRC-valid orders with a bad field: Python decode refuses, the master NAKs."""

    def raw(type_id: int, seq: int, payload: bytes) -> str:
        body = bytes((type_id, len(payload), seq)) + payload
        return (sp.SYNC + body + sp.crc16(body).to_bytes(2, "little")).hex()

    good_refs = sp.SetRefs(pulses_us=[1500] * 18, modes=[0] * 6).payload()
    cfg = bytearray(sp.default_config().payload())
    lim = bytearray(cfg)
    lim[36:38] = (2200).to_bytes(2, "little")  # min_us[0] > max_us[0] (2100)
    wdg = bytearray(cfg)
    wdg[108:110] = (5).to_bytes(2, "little")
    off = bytearray(cfg)
    off[0:2] = (-401).to_bytes(2, "little", signed=True)
    return [
        {
            "name": "set_refs_mode_3",
            "hex": raw(0x10, 20, good_refs[:36] + bytes([0, 0, 3, 0, 0, 0])),
            "nak_order": 0x10,
            "nak_code": int(sp.NakCode.BAD_VALUE),
        },
        {
            "name": "config_min_above_max",
            "hex": raw(0x14, 21, bytes(lim)),
            "nak_order": 0x14,
            "nak_code": int(sp.NakCode.BAD_VALUE),
        },
        {
            "name": "config_watchdog_too_short",
            "hex": raw(0x14, 22, bytes(wdg)),
            "nak_order": 0x14,
            "nak_code": int(sp.NakCode.BAD_VALUE),
        },
        {
            "name": "config_offset_too_big",
            "hex": raw(0x14, 23, bytes(off)),
            "nak_order": 0x14,
            "nak_code": int(sp.NakCode.BAD_VALUE),
        },
        {
            "name": "measurement_sent_to_master",
            "hex": fr_hex("measurement"),
            "nak_order": 0x80,
            "nak_code": int(sp.NakCode.NOT_AN_ORDER),
            "python_valid": True,
        },
    ]


def fr_hex(name: str) -> str:
    return dict(frames())[name].encode().hex()


def main() -> int:
    fr = dict(frames())
    header = {
        "spec": "schemas/serial_protocol.yaml",
        "schema_crc": f"0x{sp.SCHEMA_CRC:04X}",
        "generator": "tests/vectors/serial/make_vectors.py",
    }
    files = {
        "frames.json": {
            **header,
            "frames": [frame_vector(n, f) for n, f in frames()],
            "rejected_orders": rejected_orders(),
        },
        "streams.json": {**header, "streams": streams(fr)},
    }
    for name, content in files.items():
        (HERE / name).write_text(json.dumps(content, indent=1) + "\n", encoding="utf-8")
        print(f"make_vectors: wrote {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
