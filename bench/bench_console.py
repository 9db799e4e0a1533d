"""Console figures: key press -> cmd/velocity, camera frame -> page, short-step prediction error.

    ragno bench console [--json] [--presses N] [--commands N] [--modes realtime,lockstep]

On real stacks (sim, gait, console as processes; ConsoleStack from tests/console_stack.py):
- key: Chromium (Playwright) presses W on the page; the time to the first cmd/velocity
  with vx > 0 that this process receives over Zenoh, and from the release to the first
  zero. Reference: a Zenoh put -> sample on the same machine, measured in the same run
  (the floor any key press pays).
- camera: each frame's arrival at this process's Zenoh subscriber against its onload in
  the page (both on the host's wall clock), p50/p99. Reference: the frame period.
- prediction: N short steps of different kinds (direction, steps, gait) sent through the
  console's WebSocket; each one's predicted end pose against where the robot stood after
  it. Reference: the distance the step moved the robot. Both time modes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))  # the console stack harness

from console_stack import ConsoleStack, browser_missing  # noqa: E402

# (direction, steps, gait): every direction, the three gaits, one to three steps
COMMANDS = [
    ("forward", 2, "tripod"), ("back", 2, "tripod"), ("left", 2, "tripod"),
    ("right", 1, "tripod"), ("forward-left", 2, "tripod"), ("back-right", 2, "tripod"),
    ("turn-left", 2, "tripod"), ("turn-right", 1, "tripod"), ("forward", 2, "ripple"),
    ("left", 1, "ripple"), ("turn-left", 1, "ripple"), ("back", 1, "ripple"),
    ("forward-right", 2, "ripple"), ("turn-right", 2, "ripple"), ("forward", 1, "wave"),
    ("right", 1, "wave"), ("turn-left", 1, "wave"), ("back-left", 1, "wave"),
    ("forward", 3, "tripod"), ("left", 3, "tripod"),
]  # fmt: skip
HOLD_S = 0.4  # a key is held this long, then released
GAP_S = 0.6  # between presses: the robot stops and the dead-man loop is idle


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    if not xs:
        return math.nan
    return xs[min(len(xs) - 1, max(0, math.ceil(q / 100 * len(xs)) - 1))]


def ms(xs: list[float]) -> dict:
    return {"p50_ms": 1000 * pct(xs, 50), "p99_ms": 1000 * pct(xs, 99), "n": len(xs)}


def zenoh_floor(st: ConsoleStack, n: int = 50) -> list[float]:
    """Zenoh put -> sample on this machine (a second session in this process)."""
    import zenoh

    got, ev = [], threading.Event()
    key = f"ragno/{st.robot}/bench/ping"
    sub_s = zenoh.open(zenoh.Config())
    sub_s.declare_subscriber(key, lambda s: (got.append(time.perf_counter()), ev.set()))
    pub = st.session.declare_publisher(key, express=True)
    time.sleep(1.0)  # discovery
    out = []
    for _ in range(n):
        ev.clear()
        t0 = time.perf_counter()
        pub.put(b"x")
        if ev.wait(1.0):
            out.append(got[-1] - t0)
        time.sleep(0.01)
    sub_s.close()
    return out


def key_latency(st: ConsoleStack, page, presses: int) -> tuple[list[float], list[float]]:
    page.click("#take")
    page.wait_for_function("window.__console.state.operator.holder !== null", timeout=5000)
    press, release = [], []
    for _ in range(presses):
        t0 = time.monotonic()
        page.keyboard.down("w")
        st.wait(lambda t0=t0: st.first_velocity(t0, lambda vx, vy, wz: vx > 0), 2)
        go = st.first_velocity(t0, lambda vx, vy, wz: vx > 0)
        time.sleep(HOLD_S)
        t1 = time.monotonic()
        page.keyboard.up("w")
        st.wait(lambda t1=t1: st.first_velocity(t1, lambda vx, vy, wz: vx == 0), 2)
        stop = st.first_velocity(t1, lambda vx, vy, wz: vx == 0)
        if go is not None:
            press.append(go - t0)
        if stop is not None:
            release.append(stop - t1)
        time.sleep(GAP_S)
    page.click("#release")
    return press, release


def camera_latency(st: ConsoleStack, page, seconds: float = 15.0) -> tuple[list[float], float]:
    """Frame arrival here (Zenoh) -> onload in the page, and the frame period."""
    from ragno.msgs import keys
    from ragno.runtime import codec

    seen: dict[float, float] = {}

    def on(sample) -> None:
        msg = codec.decode(keys.CAMERA_IMAGE, sample.payload.to_bytes())
        seen[round(msg.timestamp.seconds + msg.timestamp.nanos * 1e-9, 6)] = time.time()

    sub = st.session.declare_subscriber(keys.CAMERA_IMAGE.expr(st.robot), on)
    page.evaluate("window.__console.frames.length = 0")
    time.sleep(seconds)
    sub.undeclare()
    frames = page.evaluate("window.__console.frames")
    lat = [
        f["t"] / 1000 - seen[round(f["stamp"], 6)] for f in frames if round(f["stamp"], 6) in seen
    ]
    arrivals = sorted(seen.values())
    period = (
        statistics.median(b - a for a, b in zip(arrivals, arrivals[1:], strict=False))
        if len(arrivals) > 2
        else math.nan
    )
    return lat, period


def short_steps(st: ConsoleStack, n: int, log) -> list[dict]:
    """n short steps through the console's WebSocket; each one's prediction error."""
    from websockets.sync.client import connect

    out = []
    with connect(st.url.replace("http", "ws") + "ws", max_size=None) as ws:

        def until(kind: str, timeout: float) -> dict:
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                raw = ws.recv(timeout=max(0.01, end - time.monotonic()))
                if isinstance(raw, bytes):
                    continue
                m = json.loads(raw)
                if m["type"] in (kind, "error"):
                    return m
            raise TimeoutError(f"no {kind} within {timeout} s")

        until("hello", 10)
        ws.send(json.dumps({"type": "take"}))
        until("ack", 10)
        for i in range(n):
            direction, steps, gait = COMMANDS[i % len(COMMANDS)]
            step = {"direction": direction, "steps": steps, "gait": gait, "speed": 1.0}
            ws.send(json.dumps({"type": "send", "step": step}))
            pred = until("prediction", 120)
            res = until("step_result", 120)
            if res["type"] == "error" or pred["type"] == "error":
                raise RuntimeError(f"step {step}: {res.get('error') or pred.get('error')}")
            p = pred["prediction"]
            res["wall_s"], res["sim_s"] = p["wall_s"], p["sim_s"]
            out.append(res)
            print(
                f"   {i + 1:2d} {steps} {gait:6s} {direction:13s} "
                f"moved {1000 * res['moved_m']:4.0f} mm"
                f"  error {1000 * res['error_m']:5.1f} mm "
                f"{math.degrees(res['error_yaw_rad']):+5.1f} deg"
                f"  (prediction {p['sim_s']:.1f} s sim in {p['wall_s']:.1f} s)",
                file=log,
                flush=True,
            )
    return out


def step_figures(results: list[dict]) -> dict:
    err = [r["error_m"] for r in results]
    moved = [r["moved_m"] for r in results]
    yaw = [abs(math.degrees(r["error_yaw_rad"])) for r in results]
    speed = [r["sim_s"] / r["wall_s"] for r in results if r["wall_s"] > 0]
    return {
        "commands": len(results),
        "error_mm_median": 1000 * statistics.median(err),
        "error_mm_max": 1000 * max(err),
        "yaw_error_deg_median": statistics.median(yaw),
        "yaw_error_deg_max": max(yaw),
        "moved_mm_median": 1000 * statistics.median(moved),
        "error_vs_moved": sum(err) / max(1e-9, sum(moved)),
        "prediction_x_realtime_median": statistics.median(speed) if speed else math.nan,
    }


def main() -> int:
    ap = argparse.ArgumentParser(prog="ragno bench console", description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--presses", type=int, default=30, help="key presses to time")
    ap.add_argument("--commands", type=int, default=20, help="short steps per time mode")
    ap.add_argument("--modes", default="realtime,lockstep", help="time modes for the short steps")
    args = ap.parse_args()
    why = browser_missing()
    if why:
        print(f"ragno bench console: {why}", file=sys.stderr)
        return 2
    log = sys.stderr if args.json else sys.stdout
    # the machine's load, at the start and the end: real-time figures depend on it
    fig: dict = {"load_avg_1min_start": os.getloadavg()[0], "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        modes = [m for m in args.modes.split(",") if m]
        for mode in modes:
            lockstep = mode == "lockstep"
            print(f"== {mode} stack", file=log, flush=True)
            with ConsoleStack(Path(tmp) / mode, lockstep=lockstep, camera=not lockstep) as st:
                if not lockstep:
                    page = st.page()
                    floor = zenoh_floor(st)
                    press, release = key_latency(st, page, args.presses)
                    cam, period = camera_latency(st, page)
                    fig["zenoh_floor"] = ms(floor)
                    fig["key_press_to_cmd"] = ms(press)
                    fig["key_release_to_zero_cmd"] = ms(release)
                    fig["key_press_vs_zenoh_floor"] = pct(press, 50) / max(1e-9, pct(floor, 50))
                    fig["camera_to_page"] = ms(cam)
                    fig["camera_frame_period_ms"] = 1000 * period
                    fig["camera_p50_vs_period"] = pct(cam, 50) / period
                    for k in ("key_press_to_cmd", "key_release_to_zero_cmd", "camera_to_page"):
                        f = fig[k]
                        print(
                            f"   {k:26s} p50 {f['p50_ms']:6.1f} ms  "
                            f"p99 {f['p99_ms']:6.1f} ms  (n={f['n']})",
                            file=log,
                        )
                    print(
                        f"   zenoh put->sample p50 {fig['zenoh_floor']['p50_ms']:.2f} ms; "
                        f"camera frame period {fig['camera_frame_period_ms']:.0f} ms",
                        file=log,
                    )
                try:
                    results = short_steps(st, args.commands, log)
                except Exception:
                    for name in ("console", "gait", "sim"):  # what the stack said
                        print(f"-- {name} log:\n{st.log(name)[-3000:]}", file=sys.stderr)
                    raise
                fig[f"prediction_{mode}"] = step_figures(results)
                f = fig[f"prediction_{mode}"]
                print(f"   prediction error ({mode}): median {f['error_mm_median']:.1f} mm, max "
                      f"{f['error_mm_max']:.1f} mm, yaw median {f['yaw_error_deg_median']:.1f} deg "
                      f"max {f['yaw_error_deg_max']:.1f} deg; {100 * f['error_vs_moved']:.1f} % of "
                      f"the distance moved; prediction "
                      f"{f['prediction_x_realtime_median']:.1f}x real time",
                      file=log, flush=True)  # fmt: skip
    fig["load_avg_1min_end"] = os.getloadavg()[0]
    print(
        f"   load average {fig['load_avg_1min_start']:.1f} -> {fig['load_avg_1min_end']:.1f} "
        f"on {fig['cpus']} cpus",
        file=log,
    )
    if args.json:
        print(json.dumps(fig, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
