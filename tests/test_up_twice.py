"""A second `ragno up` on the same machine does not hijack the first robot (issue 16): a busy
router port, or the robot's services already alive, is a clear error before anything
starts, exit code 2."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import wait_until

from ragno.cli.params import alive
from ragno.launch import preflight

REPO = Path(__file__).resolve().parent.parent
RAGNO = str(Path(sys.executable).with_name("ragno"))
UP_S = 30  # a refused launch ends well within this


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def up_env(robot: str, port: int) -> dict[str, str]:
    return {
        **os.environ,
        "RAGNO_ROBOT": robot,
        "RAGNO_ZENOH_PORT": str(port),
        "RAGNO_ROUTER_LISTEN": f"tcp/127.0.0.1:{port}",
    }


def up(robot: str, port: int, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [RAGNO, "up", "--no-color", "-f", str(REPO / "compose.yaml"), *args],
        env=up_env(robot, port),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def test_listen_endpoints_and_a_busy_port():
    argv = ["ragno", "router", "--listen", "tcp/0.0.0.0:7447", "--listen=tcp/[::1]:7448"]
    assert preflight.listen_endpoints(argv) == ["tcp/0.0.0.0:7447", "tcp/[::1]:7448"]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert preflight.port_in_use("127.0.0.1", port)
        assert preflight.port_in_use("0.0.0.0", port)
    assert not preflight.port_in_use("127.0.0.1", port)


@pytest.mark.slow
def test_a_second_up_is_refused_and_the_first_robot_keeps_running(zsession, robot_name):
    port = free_port()
    first = up(robot_name, port, "-s", "gait")
    try:
        assert wait_until(lambda: "gait" in alive(zsession, robot_name, 0.5), 40), (
            first.poll(),
            first.stdout and first.stdout.read1() if first.poll() is not None else "",
        )
        # the same machine, the same port: the router's port is in use
        second = up(robot_name, port, "-s", "gait")
        out, _ = second.communicate(timeout=UP_S)
        assert second.returncode == 2, out
        assert f"port {port}" in out and "already in use" in out, out
        assert "starting" not in out  # nothing was started
        # another port, the same robot name: its gait is alive already
        second = up(robot_name, free_port(), "-s", "gait")
        out, _ = second.communicate(timeout=UP_S)
        assert second.returncode == 2, out
        assert f"robot {robot_name!r} is already running gait" in out, out
        assert first.poll() is None
        assert "gait" in alive(zsession, robot_name, 0.5)
    finally:
        os.killpg(first.pid, 15)
        first.communicate(timeout=20)
    time.sleep(0.1)


def test_a_router_on_a_busy_port_says_so_without_a_traceback():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run(
            [RAGNO, "router", "--no-multicast", "--listen", f"tcp/127.0.0.1:{port}"],
            capture_output=True,
            text=True,
            timeout=UP_S,
        )
    assert r.returncode == 2, r.stderr
    assert "the port is already in use" in r.stderr and "Traceback" not in r.stderr
