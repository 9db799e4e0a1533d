"""A stack on this host for the fault tests: its router port, its environment, a client of it,
and what the test watches of the robot."""

from __future__ import annotations

import json
import math
import socket
import threading
import time

import zenoh

from ragno.msgs import JointState
from ragno.runtime import secure
from ragno.runtime.node import NodeOptions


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
