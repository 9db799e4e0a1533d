"""Recorder throughput: the recorder's queue and writer thread vs a bare mcap writer."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from mcap.writer import CompressionType  # noqa: E402
from mcap.writer import Writer as BareWriter  # noqa: E402
from ragno.services.recorder.writer import Recorder  # noqa: E402

from ragno.msgs import keys  # noqa: E402
from ragno.record import mcap_io  # noqa: E402

STACK_KEYS = (
    keys.STATE_JOINTS,
    keys.STATE_CONTACTS,
    keys.STATE_IMU,
    keys.TRUTH_POSE,
    keys.SIM_CLOCK,
    keys.GAIT_PHASE,
)


def stack_traffic(seconds: float, robot: str = "bench") -> list[tuple[int, str, bytes]]:
    """(log ns, key, bytes): 6 keys at 50 Hz and a 320x240 JPEG at 10 Hz, like the sim.

    Every frame is a different image: identical frames would compress to nothing.
    """
    from test_recorder import jpeg, stack_message

    out, t0 = [], time.time_ns()
    for i in range(int(seconds * 50)):
        t = i / 50
        for spec in STACK_KEYS + (keys.CAMERA_IMAGE,):
            if spec is keys.CAMERA_IMAGE and i % 5:
                continue
            image = jpeg(seed=i) if spec is keys.CAMERA_IMAGE else b""
            out.append(
                (
                    t0 + int(t * 1e9),
                    spec.expr(robot),
                    stack_message(spec, t, i + 1, image).SerializeToString(),
                )
            )
    return out


def small_burst(n: int, robot: str = "bench") -> list[tuple[int, str, bytes]]:
    from test_recorder import stack_message

    t0 = time.time_ns()
    key = keys.SIM_CLOCK.expr(robot)
    return [
        (t0 + i * 1000, key, stack_message(keys.SIM_CLOCK, i * 1e-6, i + 1).SerializeToString())
        for i in range(n)
    ]


def run_recorder(msgs, path: str, derived: bool) -> float:
    rec = Recorder(mcap_io.McapWriter(path), derived=derived).start()
    t0 = time.perf_counter()
    for log_ns, key, data in msgs:
        rec.put(key, data, log_ns)
    rec.stop()
    took = time.perf_counter() - t0
    assert rec.written == len(msgs) and rec.dropped == 0
    return took


def run_bare(msgs, path: str) -> float:
    """The least a writer can do: registered channels, add_message, zstd chunks, finish."""
    t0 = time.perf_counter()
    with open(path, "wb") as f:
        w = BareWriter(f, chunk_size=mcap_io.DEFAULT_CHUNK_SIZE, compression=CompressionType.ZSTD)
        w.start()
        ids: dict[str, int] = {}
        for log_ns, key, data in msgs:
            cid = ids.get(key)
            if cid is None:
                spec = mcap_io.spec_for_key(key)
                sid = w.register_schema(
                    spec.type_name, "protobuf", mcap_io.file_descriptor_set(spec.type_name)
                )
                cid = ids[key] = w.register_channel(key, "protobuf", sid)
            w.add_message(cid, log_ns, data, log_ns)
        w.finish()
    return time.perf_counter() - t0


def measure(name: str, msgs, tmp: str, repeat: int) -> dict:
    nbytes = sum(len(d) for _, _, d in msgs)
    best = {}
    for label, fn in (
        ("recorder", lambda p: run_recorder(msgs, p, True)),
        ("recorder_no_derived", lambda p: run_recorder(msgs, p, False)),
        ("bare_mcap", lambda p: run_bare(msgs, p)),
    ):
        times, size = [], 0
        for r in range(repeat):
            path = os.path.join(tmp, f"{name}-{label}-{r}.mcap")
            times.append(fn(path))
            size = os.path.getsize(path)
            os.unlink(path)
        t = min(times)
        best[label] = {
            "s": t,
            "msgs_per_s": len(msgs) / t,
            "mb_per_s": nbytes / t / 1e6,
            "file_mb": size / 1e6,
        }
    return {
        "messages": len(msgs),
        "payload_mb": nbytes / 1e6,
        **best,
        "ratio_recorder_vs_bare": best["recorder"]["msgs_per_s"] / best["bare_mcap"]["msgs_per_s"],
        "ratio_no_derived_vs_bare": best["recorder_no_derived"]["msgs_per_s"]
        / best["bare_mcap"]["msgs_per_s"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_recorder", description=__doc__)
    ap.add_argument(
        "--seconds",
        type=float,
        default=30.0,
        help="seconds of full-stack traffic (default %(default)s)",
    )
    ap.add_argument(
        "--burst", type=int, default=50_000, help="small messages (default %(default)s)"
    )
    ap.add_argument("--repeat", type=int, default=2, help="best of N")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        stack = measure("stack", stack_traffic(args.seconds), tmp, args.repeat)
        burst = measure("burst", small_burst(args.burst), tmp, args.repeat)
    stack["x_real_time"] = args.seconds / stack["recorder"]["s"]
    out = {
        "bench": "recorder",
        "stack_seconds": args.seconds,
        "stack": stack,
        "burst": burst,
        "stack_rate_msgs_per_s": stack["messages"] / args.seconds,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    for name, r in (("full-stack traffic", stack), ("small-message burst", burst)):
        print(f"{name}: {r['messages']} messages, {r['payload_mb']:.1f} MB")
        for label in ("recorder", "recorder_no_derived", "bare_mcap"):
            x = r[label]
            print(
                f"  {label:<20} {x['msgs_per_s']:>10,.0f} msg/s  {x['mb_per_s']:>7.1f} MB/s  "
                f"file {x['file_mb']:.1f} MB"
            )
        print(
            f"  ratio recorder / bare mcap: {r['ratio_recorder_vs_bare']:.2f} "
            f"(without derived channels {r['ratio_no_derived_vs_bare']:.2f})"
        )
    print(
        f"the stack sends {out['stack_rate_msgs_per_s']:.0f} msg/s: the recorder keeps up "
        f"{stack['x_real_time']:.0f}x faster than real time"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
