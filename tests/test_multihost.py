"""Several hosts: a router on host A, services on host B reach it through a veth link."""

from __future__ import annotations

import subprocess

import pytest
from conftest import RAGNO, wait_until
from netns import NsProc, can_make_namespaces, make_hosts, robot_across

pytestmark = pytest.mark.skipif(
    can_make_namespaces() is not None, reason=can_make_namespaces() or ""
)


@pytest.fixture
def hosts():
    h = make_hosts()
    yield h
    h.delete()


def test_service_on_another_host_through_the_router(hosts, service_env, tmp_path, robot_name):
    endpoint = f"tcp/{hosts.addr_a}:7447"
    env = {**service_env, "RAGNO_ZENOH_MODE": "client", "RAGNO_ZENOH_CONNECT": endpoint}
    router = NsProc(
        hosts,
        hosts.a,
        [RAGNO, "router", "--listen", endpoint],
        service_env,
        tmp_path / "router.log",
    )
    reflex = NsProc(hosts, hosts.b, [RAGNO, "reflex"], env, tmp_path / "reflex.log")
    try:
        # A client on host A (beside the router) sees the service that runs on host B.
        def answered() -> bool:
            r = subprocess.run(
                hosts.cmd(hosts.a, [RAGNO, "params", "reflex", "--timeout", "1"]),
                env=env,
                capture_output=True,
                text=True,
                timeout=30,
            )
            return r.returncode == 0 and "missed_grace_s" in r.stdout

        assert wait_until(answered, 30, 0.5), reflex.output() + router.output()
    finally:
        assert reflex.stop() == 0, reflex.output()
        assert router.stop() == 0, router.output()


PROBE = r"""
import json, sys, time
from ragno.runtime import codec
from ragno.msgs import VelocityCommand, keys
from ragno.runtime.options import NodeOptions, open_session
robot, endpoint, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
s = open_session(NodeOptions(robot=robot, mode="client", connect=[endpoint]))
poses = []
def on_pose(m):
    poses.append(codec.decode(keys.TRUTH_POSE, m.payload.to_bytes()))
sub = s.declare_subscriber(keys.TRUTH_POSE.expr(robot), on_pose)
pub = s.declare_publisher(keys.CMD_VELOCITY.expr(robot))
t_end = time.monotonic() + 60
while not poses and time.monotonic() < t_end:
    time.sleep(0.1)
x0 = poses[-1].x if poses else None
cmd = VelocityCommand(vx=0.1)
t_end = time.monotonic() + seconds
while time.monotonic() < t_end:
    cmd.header.seq += 1
    pub.put(codec.encode(cmd))
    time.sleep(0.1)
print(json.dumps({"x0": x0, "x1": poses[-1].x if poses else None, "n": len(poses)}))
sub.undeclare()
s.close()
"""


def test_robot_walks_with_gait_on_another_host(hosts, service_env, tmp_path, robot_name):
    """Router and sim on host A, the gait service on host B: commands cross the veth link."""
    import json

    endpoint, env, procs = robot_across(hosts, service_env, tmp_path)
    try:
        import sys

        r = subprocess.run(
            hosts.cmd(hosts.a, [sys.executable, "-c", PROBE, robot_name, endpoint, "6"]),
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr + "".join(p.output() for p in procs)
        out = json.loads(r.stdout.strip().splitlines()[-1])
        assert out["x0"] is not None, "no pose from the sim on host A"
        walked = out["x1"] - out["x0"]
        assert walked > 0.2, (out, procs[2].output()[-2000:])
        assert "mode=client" in procs[2].output()
    finally:
        for p in reversed(procs):
            assert p.stop() == 0, p.output()
