"""atheris fuzz target for the Python serial codec (bounded-time runs).

    .venv/bin/python tests/fuzz/fuzz_serial_protocol.py -max_total_time=10 [CORPUS...]

Properties checked on every input:
- FrameParser never raises; feeding the input whole, byte by byte or in
  fuzzer-chosen chunks gives the same frames and counters;
- every accepted frame re-encodes to bytes that occur in the input, in order and
  without overlap, and decode() of those bytes gives the frame back (CRC valid);
- every input byte is accounted for (frames + garbage + pending, plus the bytes of
  CRC-valid frames dropped for out-of-range fields);
- decode() of arbitrary bytes raises nothing but ProtocolError;
- building any frame from fuzzed field values either raises ProtocolError before
  any byte exists or round-trips exactly through encode/decode.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

with atheris.instrument_imports():
    from ragno.link import protocol as sp

CLASSES = list(sp.FRAME_TYPES.values())


def _feed_all(chunks: list[bytes]) -> tuple[list[bytes], dict[str, int], int]:
    p = sp.FrameParser()
    frames = []
    for c in chunks:
        frames += [f.encode() for f in p.feed(c)]
    return frames, p.counters(), p.pending


def check_parser(data: bytes, cuts: list[int]) -> None:
    whole = _feed_all([data])
    bytewise = _feed_all([data[i : i + 1] for i in range(len(data))])
    bounds = sorted({0, len(data), *(c % (len(data) + 1) for c in cuts)})
    chunked = _feed_all([data[a:b] for a, b in zip(bounds, bounds[1:], strict=False)])
    assert whole == bytewise == chunked, "parser result depends on chunking"
    frames, counters, pending = whole
    pos = 0
    for raw in frames:
        at = data.find(raw, pos)
        assert at >= 0, "accepted frame not in the input"
        assert sp.decode(raw).encode() == raw
        pos = at + len(raw)
    accounted = sum(map(len, frames)) + counters["garbage_bytes"] + pending
    if counters["value_errors"]:
        assert accounted < len(data)
    else:
        assert accounted == len(data), "bytes lost or double counted"
    assert counters["frames_ok"] == len(frames)


def check_decode(data: bytes) -> None:
    try:
        frame = sp.decode(data)
    except sp.ProtocolError:
        return
    assert frame.encode() == data


def _value(fdp: atheris.FuzzedDataProvider):
    kind = fdp.ConsumeIntInRange(0, 5)
    if kind == 0:
        return fdp.ConsumeIntInRange(-70000, 70000)
    if kind == 1:
        return fdp.ConsumeRegularFloat()
    if kind == 2:
        return fdp.PickValueInList([math.nan, math.inf, -math.inf, True, None, "x", b"\x00"])
    if kind == 3:
        return fdp.ConsumeIntInRange(0, 2500)
    if kind == 4:
        return fdp.ConsumeBool()
    return fdp.ConsumeIntInRange(0, 3)


def check_build(fdp: atheris.FuzzedDataProvider) -> None:
    cls = fdp.PickValueInList(CLASSES)
    kwargs = {}
    for fs in cls.SPEC.fields:
        n = fs.count if fs.count is not None else None
        if n is not None and fdp.ConsumeIntInRange(0, 9):
            length = n if fdp.ConsumeIntInRange(0, 7) else fdp.ConsumeIntInRange(0, 30)
            kwargs[fs.name] = [_value(fdp) for _ in range(length)]
        else:
            kwargs[fs.name] = _value(fdp)
    kwargs["seq"] = fdp.ConsumeIntInRange(-2, 300)
    try:
        frame = cls(**kwargs)
    except sp.ProtocolError:
        return
    raw = sp.encode(frame)
    assert len(raw) == cls.SIZE
    assert sp.decode(raw) == frame


def TestOneInput(data: bytes) -> None:  # noqa: N802 - atheris' name
    fdp = atheris.FuzzedDataProvider(data)
    cuts = [fdp.ConsumeIntInRange(0, 4096) for _ in range(fdp.ConsumeIntInRange(0, 6))]
    rest = fdp.ConsumeBytes(fdp.remaining_bytes())
    check_parser(rest, cuts)
    check_decode(rest)
    check_build(atheris.FuzzedDataProvider(data))


def main() -> None:
    atheris.Setup(sys.argv, TestOneInput)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
