"""A stack on this host for the fault tests: its router port, its environment, a client of it,
what the test watches of the robot, and a stack walking under a steady command."""

from __future__ import annotations

import contextlib
import json
import math
import socket
import threading
import time
from pathlib import Path

import zenoh

from ragno.launch.launcher import Stack
from ragno.msgs import JointState, VelocityCommand, keys
from ragno.runtime import codec, secure
from ragno.runtime.options import NodeOptions


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stack_env(robot: str, port: int, **more: str) -> dict[str, str]:
    """The environment of a `Stack` whose router listens on 127.0.0.1:port."""
    return {
        "RAGNO_ROBOT": robot,
        "RAGNO_ZENOH_PORT": str(port),
        "RAGNO_ROUTER_LISTEN": f"tcp/127.0.0.1:{port}",
        **more,
    }


def router_client(port: int, secure_dir: str | None = None, role: str = "operator"):
    """A Zenoh client session of the stack's router (in secure mode: mutual TLS with the
    certificate of `role`)."""
    if secure_dir:
        env = {
            "RAGNO_ZENOH_MODE": "client",
            "RAGNO_ZENOH_CONNECT": f"tcp/127.0.0.1:{port}",
            secure.ENV_DIR: secure_dir,
            secure.ENV_ROLE: role,
        }
        return zenoh.open(NodeOptions.from_env(env).zenoh_config_obj())
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    return zenoh.open(conf)


class Watch:
    """What the test sees of the robot: pose, watchdog flag, health events."""

    def __init__(self):
        self.lock = threading.Lock()
        self.pose = None
        self.poses: list[tuple[float, float, float, float]] = []  # wall t, x, z, tilt
        self.watchdog = False
        self.watchdog_seen = False
        self.health: list[tuple[str, int]] = []

    def on_pose(self, m) -> None:
        with self.lock:
            self.pose = m
            tilt = math.degrees(math.hypot(m.roll, m.pitch))
            self.poses.append((time.monotonic(), m.x, m.z, tilt))

    def on_joints(self, m: JointState) -> None:
        self.watchdog = m.watchdog_tripped
        self.watchdog_seen |= m.watchdog_tripped

    def x(self) -> float:
        with self.lock:
            return self.pose.x if self.pose else float("nan")


def subscribe(session, spec, key: str, fn):
    """A subscriber of `key` that hands `fn` each message decoded as `spec`."""
    return session.declare_subscriber(
        key, lambda smp: fn(codec.decode(spec, smp.payload.to_bytes()))
    )


class Driver:
    """A commander repeating one forward velocity at 10 Hz, as a console held forward."""

    def __init__(self, session, robot: str, vx: float = 0.10):
        self._pub = session.declare_publisher(keys.CMD_VELOCITY.expr(robot))
        self._msg = VelocityCommand(vx=vx)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._msg.header.seq += 1
            self._pub.put(codec.encode(self._msg))
            self._stop.wait(0.1)

    def __enter__(self) -> Driver:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


@contextlib.contextmanager
def walking_stack(log_dir: Path, robot: str, services: list[str], **env: str):
    """compose.yaml's `services` on this host, walked forward at 0.1 m/s by a router client
    that watches truth pose and joints: yields (stack, watch, client session) once the
    robot has walked 5 cm, so a test starts its fault on a robot that walks."""
    from conftest import REPO, wait_until  # the pytest side only (bench/ imports this file)

    port = free_port()
    w = Watch()
    with (
        open(log_dir / "stack.log", "w") as log,
        Stack(
            REPO / "compose.yaml",
            services=services,
            env=stack_env(robot, port, **env),
            out=log,
            backoff=(0.5, 2.0),
        ) as stack,
    ):
        s = router_client(port)
        try:
            subs = [
                subscribe(s, keys.TRUTH_POSE, keys.TRUTH_POSE.expr(robot), w.on_pose),
                subscribe(s, keys.STATE_JOINTS, keys.STATE_JOINTS.expr(robot), w.on_joints),
            ]
            with Driver(s, robot):
                assert wait_until(lambda: w.pose is not None, 30), stack.tail("sim")
                x0 = w.x()
                assert wait_until(lambda: w.x() - x0 > 0.05, 30), stack.tail("gait")
                yield stack, w, s
            for x in subs:
                x.undeclare()
        finally:
            s.close()
