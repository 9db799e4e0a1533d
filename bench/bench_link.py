"""Serial link throughput: SET_REFS + STATE_REQUEST -> MEASUREMENT exchanges/s vs the baud limit.

The host side is the bridge's own `SerialLink`; the robot side is the virtual robot
(tests/virtual_robot.py) in its own process on a pty. A pty has no baud rate: bytes
cross it instantly. So the virtual robot paces itself to the UART's timing: 8N1 is 10
bit times per byte, 86.8 us at 115200 baud, and each frame is handled (uplink) or
delivered to the host (downlink) only when its last byte would have crossed the wire.
With --duplex half (default) both directions share one timeline, which is the
assumption behind the limit printed here, baud / 10 / EXCHANGE_BYTES (111 bytes: 49 +
7 + 55) = 103.8 exchanges/s; --duplex full gives each direction its own UART, as RS-232
has, whose bound is the larger direction's bytes (56 up).

Pipelining: `--depth N` keeps N exchanges in flight, so the host's turnaround (read,
parse, build the next frames, write) overlaps the wire time instead of adding to it.
The paper's link carried 10 control frames per second; the goal is >= 80 % of the limit
and >= 5x the paper.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # run from a checkout

from ragno.services.bridge.link import SerialLink  # noqa: E402

from ragno.link import protocol as sp  # noqa: E402

PAPER_FRAMES_PER_S = 10.0


def run_exchanges(link: SerialLink, seconds: float, depth: int, warmup: float = 0.3) -> dict:
    """Keep `depth` exchanges in flight for `seconds`; count the measurements that come back."""
    slots = threading.Semaphore(depth)
    got: list[float] = []
    rtts: list[float] = []

    def on_frame(frame, rtt):
        if isinstance(frame, sp.Measurement) and rtt is not None:
            got.append(time.perf_counter())
            rtts.append(rtt)
            slots.release()

    link.on_frame = on_frame
    pulses = [1500] * sp.NUM_SERVOS
    modes = [sp.ReflexMode.STANCE] * sp.NUM_LEGS
    t_start = time.perf_counter()
    t_end = t_start + warmup + seconds
    sent = 0
    while time.perf_counter() < t_end:
        if not slots.acquire(timeout=1.0):
            raise RuntimeError("the virtual robot stopped answering")
        pulses[sent % sp.NUM_SERVOS] = 1400 + sent % 200  # a moving reference
        link.send(
            sp.SetRefs(pulses_us=pulses, modes=modes, seq=link.next_seq()),
            sp.StateRequest(seq=link.next_seq()),
        )
        sent += 1
    for _ in range(depth):  # let the tail come back
        slots.acquire(timeout=1.0)
    t0, t1 = t_start + warmup, t_end
    n = sum(1 for t in got if t0 <= t < t1)
    window = sorted(rtts[len(rtts) // 10 :]) or [float("nan")]
    return {
        "exchanges_per_s": n / seconds,
        "sent": sent,
        "answered": len(got),
        "rtt_ms_p50": 1000 * window[len(window) // 2],
        "rtt_ms_p99": 1000 * window[min(len(window) - 1, int(0.99 * len(window)))],
    }


def measure(duplex: str, baud: int, seconds: float, depth: int, tmp: Path) -> dict:
    link_path = tmp / f"robot-{duplex}-{depth}.tty"
    robot = subprocess.Popen(
        [
            sys.executable,
            str(ROOT / "tests" / "virtual_robot.py"),
            "--link",
            str(link_path),
            "--pace-baud",
            str(baud),
            "--duplex",
            duplex,
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = robot.stdout.readline()
        if not line.startswith("ready"):
            raise RuntimeError(f"virtual robot did not start: {line!r}")
        link = SerialLink(str(link_path), baud)
        link.open()
        try:
            res = run_exchanges(link, seconds, depth)
            res.update({k: v for k, v in link.parser.counters().items() if k != "frames_ok"})
        finally:
            link.close()
    finally:
        robot.terminate()
        robot.wait(timeout=5)
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_link", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="measuring time per run")
    ap.add_argument("--depth", type=int, default=2, help="exchanges in flight (1: none)")
    ap.add_argument(
        "--duplex",
        choices=("half", "full"),
        default="half",
        help="wire model of the paced robot (default half: the limit's model)",
    )
    ap.add_argument("--baud", type=int, default=sp.BAUD)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    up = sp.SetRefs.SIZE + sp.StateRequest.SIZE
    down = sp.Measurement.SIZE
    bytes_per_s = args.baud / sp.BITS_PER_BYTE
    limit = bytes_per_s / (up + down if args.duplex == "half" else max(up, down))
    with tempfile.TemporaryDirectory(prefix="bench_link") as tmp:
        piped = measure(args.duplex, args.baud, args.seconds, args.depth, Path(tmp))
        single = (
            measure(args.duplex, args.baud, min(args.seconds, 2.0), 1, Path(tmp))
            if args.depth > 1
            else piped
        )
    rate = piped["exchanges_per_s"]
    out = {
        "bench": "link",
        "exchanges_per_s": rate,
        "limit_per_s": limit,
        "ratio": rate / limit,
        "paper_frames_per_s": PAPER_FRAMES_PER_S,
        "vs_paper": rate / PAPER_FRAMES_PER_S,
        "goal_met": rate >= 0.8 * limit and rate >= 5 * PAPER_FRAMES_PER_S,
        "unpipelined_per_s": single["exchanges_per_s"],
        "depth": args.depth,
        "duplex": args.duplex,
        "baud": args.baud,
        "exchange_bytes": up + down,
        "rtt_ms_p50": piped["rtt_ms_p50"],
        "rtt_ms_p99": piped["rtt_ms_p99"],
        "crc_errors": piped["crc_errors"],
        "garbage_bytes": piped["garbage_bytes"],
    }
    clean = piped["crc_errors"] == 0 and piped["garbage_bytes"] == 0
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"serial link at {args.baud} baud 8N1, {args.duplex} duplex, "
            f"{up + down} bytes per exchange"
        )
        print(
            f"  pipelined (depth {args.depth}): {rate:7.1f} exchanges/s "
            f"= {out['ratio']:.1%} of {limit:.1f}/s, {out['vs_paper']:.1f}x the paper's 10/s"
        )
        print(f"  one at a time      : {out['unpipelined_per_s']:7.1f} exchanges/s")
        print(
            f"  round trip         : p50 {out['rtt_ms_p50']:.2f} ms, p99 {out['rtt_ms_p99']:.2f} ms"
        )
        print(f"  goal (>= 80 % of the limit, >= 5x the paper): {out['goal_met']}")
    return 0 if clean else 1


if __name__ == "__main__":
    sys.exit(main())
