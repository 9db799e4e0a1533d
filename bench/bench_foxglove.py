"""Foxglove live latency: a Zenoh message -> the WebSocket client, against Zenoh alone.

`ragno foxglove` runs as its own process on real Zenoh; this process publishes the sim's
traffic (state/joints, state/contacts, state/imu, truth/pose, sim/clock at 50 Hz and a
JPEG camera/image at 10 Hz), receives it once directly on a second Zenoh session (the
reference: what any Zenoh subscriber sees) and once through the server as a Foxglove
client subscribed like an app with its panels open (joints, camera, truth, /tf, /scene).
Per state/joints message: publish -> Zenoh subscriber, publish -> WebSocket client, and
the difference (what the server adds), p50 and p99; /tf (derived from the joints on the
server's worker thread) the same way. Two traffic rates: real time (50 Hz) and lockstep
(the same traffic `--lockstep-x` times faster, as a lockstep sim sends it).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import zenoh  # noqa: E402
from foxglove_client import FoxgloveClient  # noqa: E402

from ragno.msgs import (  # noqa: E402
    BodyPose,
    Clock,
    CompressedImage,
    FootContacts,
    FrameTransforms,
    Imu,
    JointState,
    keys,
)

RAGNO = str(Path(sys.executable).with_name("ragno"))
RATE_HZ = 50.0  # the sim's state rate
CAMERA_EVERY = 5  # camera/image at 10 Hz
SETTLE_S = 1.0  # after subscribing, before measuring: channels advertised, subscriptions in


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _jpeg(seed: int) -> bytes:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)
    return cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])[1].tobytes()


def _stamp(msg, seq: int, t: float):
    if "header" in msg.DESCRIPTOR.fields_by_name:
        msg.header.seq = seq
        msg.header.stamp.FromNanoseconds(int(t * 1e9))
    else:
        msg.timestamp.FromNanoseconds(int(t * 1e9))
    return msg.SerializeToString()


def tick_messages(i: int, t: float, image: bytes) -> list[tuple[object, bytes]]:
    q = [0.1 * np.sin(t + j) for j in range(18)]
    out = [
        (keys.STATE_JOINTS, _stamp(JointState(position=q), i, t)),
        (keys.STATE_CONTACTS, _stamp(FootContacts(contact=[True] * 6), i, t)),
        (keys.STATE_IMU, _stamp(Imu(), i, t)),
        (keys.TRUTH_POSE, _stamp(BodyPose(x=0.001 * i, z=0.1), i, t)),
        (keys.SIM_CLOCK, _stamp(Clock(sim_time=t, tick=i), i, t)),
    ]
    if i % CAMERA_EVERY == 0:
        out.append((keys.CAMERA_IMAGE, _stamp(CompressedImage(format="jpeg", data=image), i, t)))
    return out


def percentiles(xs: list[float]) -> dict:
    if not xs:
        return {"n": 0, "p50_ms": float("nan"), "p99_ms": float("nan")}
    a = np.array(xs) * 1e3
    return {
        "n": len(xs),
        "p50_ms": float(np.percentile(a, 50)),
        "p99_ms": float(np.percentile(a, 99)),
    }


class Probe:
    """Receive times (perf_counter) per joint-state seq on Zenoh and on the WebSocket."""

    def __init__(self):
        self.sent: dict[int, float] = {}
        self.zenoh: dict[int, float] = {}
        self.ws: dict[int, float] = {}
        self.tf: dict[int, float] = {}  # by the joints' stamp (ns) -> seq below
        self.stamp_seq: dict[int, int] = {}

    def on_zenoh(self, sample) -> None:
        t = time.perf_counter()
        self.zenoh[JointState.FromString(sample.payload.to_bytes()).header.seq] = t

    def on_ws(self, topic: str, t: float, _log: int, data: bytes) -> None:
        if topic.endswith("/state/joints"):
            self.ws[JointState.FromString(data).header.seq] = t
        elif topic == "/tf":
            tf = FrameTransforms.FromString(data)
            if tf.transforms and tf.transforms[0].parent_frame_id == "body":
                seq = self.stamp_seq.get(tf.transforms[0].timestamp.ToNanoseconds())
                if seq is not None:
                    self.tf[seq] = t

    def figures(self) -> dict:
        z = [self.zenoh[s] - self.sent[s] for s in self.sent if s in self.zenoh]
        w = [self.ws[s] - self.sent[s] for s in self.sent if s in self.ws]
        added = [self.ws[s] - self.zenoh[s] for s in self.sent if s in self.ws and s in self.zenoh]
        tf = [self.tf[s] - self.sent[s] for s in self.tf if s in self.sent]
        out = {
            "sent": len(self.sent),
            "zenoh": percentiles(z),
            "websocket": percentiles(w),
            "added": percentiles(added),
            "tf": percentiles(tf),
            "lost_ws": len(self.sent) - len(w),
        }
        out["ratio_ws_vs_zenoh_p50"] = out["websocket"]["p50_ms"] / out["zenoh"]["p50_ms"]
        return out


def run_mode(robot: str, port: int, seconds: float, speedup: float) -> dict:
    """One traffic rate: `speedup` x 50 Hz for `seconds` of wall time."""
    pub_s, sub_s = zenoh.open(zenoh.Config()), zenoh.open(zenoh.Config())
    probe = Probe()
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")
    client.on_message = probe.on_ws
    try:
        sub = sub_s.declare_subscriber(keys.STATE_JOINTS.expr(robot), probe.on_zenoh)
        pubs = {}
        images = [_jpeg(s) for s in range(4)]
        period = 1.0 / (RATE_HZ * speedup)
        i, wanted = 0, None
        t_end = None
        t_next = time.perf_counter()
        while True:
            i += 1
            t_sim = i / RATE_HZ
            for spec, data in tick_messages(i, t_sim, images[i % len(images)]):
                key = spec.expr(robot)
                pub = pubs.get(key) or pubs.setdefault(key, pub_s.declare_publisher(key))
                if spec is keys.STATE_JOINTS and t_end is not None:
                    probe.stamp_seq[int(t_sim * 1e9)] = i
                    probe.sent[i] = time.perf_counter()
                pub.put(data)
            if wanted is None and {keys.STATE_JOINTS.expr(robot), "/tf"} <= client.topics():
                wanted = [
                    keys.STATE_JOINTS.expr(robot),
                    keys.CAMERA_IMAGE.expr(robot),
                    keys.TRUTH_POSE.expr(robot),
                    "/tf",
                    "/scene",
                ]
                for topic in wanted:
                    if client.channel(topic) is not None:
                        client.subscribe(topic)
                t_start = time.perf_counter() + SETTLE_S
            if wanted is not None and t_end is None and time.perf_counter() >= t_start:
                t_end = time.perf_counter() + seconds
            if t_end is not None and time.perf_counter() >= t_end:
                break
            t_next += period
            delay = t_next - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -10 * period:
                t_next = time.perf_counter()  # fell behind: no catch-up burst
        time.sleep(0.5)  # the last messages arrive
        sub.undeclare()
        out = probe.figures()
        out["rate_hz"] = RATE_HZ * speedup
        out["jpeg_kb"] = len(images[0]) / 1024
        out["achieved_hz"] = len(probe.sent) / seconds
        return out
    finally:
        client.close()
        pub_s.close()
        sub_s.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_foxglove", description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="per mode (default %(default)s)")
    ap.add_argument(
        "--lockstep-x", type=float, default=20.0, help="lockstep traffic speed-up (default 20)"
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    robot, port = f"bench{uuid.uuid4().hex[:8]}", _free_port()
    env = {**os.environ, "RAGNO_ROBOT": robot, "RAGNO_LOG": "WARNING"}
    server = subprocess.Popen(
        [RAGNO, "foxglove", "--port", str(port), "--no-teleop"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        modes = {
            "realtime": run_mode(robot, port, args.seconds, 1.0),
            "lockstep": run_mode(robot, port, args.seconds, args.lockstep_x),
        }
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(10)
    out = {"bench": "foxglove", "seconds": args.seconds, **modes}
    if args.json:
        print(json.dumps(out))
        return 0
    for name, r in modes.items():
        print(
            f"{name}: state/joints at {r['achieved_hz']:.0f} Hz (of {r['rate_hz']:.0f}) "
            f"with the sim's other keys and a 320x240 JPEG ({r['jpeg_kb']:.0f} KiB) at "
            f"1/{CAMERA_EVERY} of it, "
            f"{r['sent']} measured, {r['lost_ws']} not on the WebSocket"
        )
        for label, what in (
            ("zenoh", "publish -> Zenoh subscriber (reference)"),
            ("websocket", "publish -> Foxglove client"),
            ("added", "added by the server"),
            ("tf", "publish -> /tf (derived) at the client"),
        ):
            x = r[label]
            print(f"  {what:<42} p50 {x['p50_ms']:6.2f} ms  p99 {x['p99_ms']:6.2f} ms  n {x['n']}")
        print(f"  ratio Foxglove client / Zenoh subscriber (p50): {r['ratio_ws_vs_zenoh_p50']:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
