"""Secure mode across two hosts (network namespaces): mutual TLS and the router's policy.

Host A runs the secure router and the sim, host B the gait; probes on host B try to get
in without a certificate, to move the joints and change the gait's parameters with the
`vision` certificate, and to walk the robot with the `run` one (docs/security.md).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import RAGNO, REPO, wait_until
from netns import NsProc, can_make_namespaces, make_hosts

from ragno.runtime.certs import init

pytestmark = [
    pytest.mark.skipif(can_make_namespaces() is not None, reason=can_make_namespaces() or ""),
    pytest.mark.slow,
]
PROBE = str(REPO / "tests" / "secure_probe.py")
PORT = 7447
# The sim standing on its own settles by well under a millimetre a second.
STILL_M = 0.005


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    """Router and sim on host A, gait on host B, all in secure mode; yields what the
    tests need: hosts, the endpoint, the environment, the processes."""
    import uuid

    tmp = tmp_path_factory.mktemp("secure")
    hosts = make_hosts()
    certs = tmp / "certs"
    init(certs, [hosts.addr_a])
    robot = f"s{uuid.uuid4().hex[:8]}"
    endpoint = f"tls/{hosts.addr_a}:{PORT}"
    env = {
        **__import__("os").environ,
        "RAGNO_ROBOT": robot,
        "RAGNO_SECURE_DIR": str(certs),
        "RAGNO_ZENOH_CONNECT": endpoint,
        "RAGNO_LOG": "INFO",
    }
    procs = {
        "router": NsProc(
            hosts, hosts.a, [RAGNO, "router", "--listen", endpoint], env, tmp / "router.log"
        ),
        "sim": NsProc(hosts, hosts.a, [RAGNO, "sim"], env, tmp / "sim.log"),
        "gait": NsProc(hosts, hosts.b, [RAGNO, "gait"], env, tmp / "gait.log"),
    }
    info = {"hosts": hosts, "endpoint": endpoint, "env": env, "procs": procs, "robot": robot}
    info["certs"], info["tmp"] = certs, tmp
    try:
        router = procs["router"]
        assert wait_until(lambda: "listening on" in router.output(), 30), router.output()
        yield info
    finally:
        codes = {name: p.stop() for name, p in reversed(procs.items())}
        hosts.delete()
        assert all(c == 0 for c in codes.values()), codes


def _probe(stack, argv: list[str], role: str | None, timeout: float = 120) -> dict:
    env = dict(stack["env"])
    if role:
        env["RAGNO_SECURE_ROLE"] = role
    hosts = stack["hosts"]
    r = subprocess.run(
        hosts.cmd(hosts.b, [sys.executable, PROBE, *argv]),
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    logs = "".join(p.output()[-1500:] for p in stack["procs"].values())
    assert r.returncode == 0, r.stderr[-2000:] + logs
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_no_certificate_no_session(stack):
    """Plain TCP, TLS without a client certificate, a certificate of another CA: refused."""
    addr = stack["hosts"].addr_a
    assert _probe(stack, ["connect", f"tcp/{addr}:{PORT}"], None)["open"] is False
    certs = stack["certs"]
    ca = str(certs / "ca.pem")
    no_cert = ["connect", stack["endpoint"]]
    assert _probe(stack, no_cert, None)["open"] is False
    foreign = stack["tmp"] / "foreign"
    init(foreign, [addr])
    other = [str(foreign / "vision.pem"), str(foreign / "vision.key")]
    assert _probe(stack, [*no_cert, ca, *other], None)["open"] is False
    # The same call with a certificate of this CA gets in: the refusals are the policy's.
    mine = [str(certs / "vision.pem"), str(certs / "vision.key")]
    assert _probe(stack, [*no_cert, ca, *mine], None)["open"] is True


def _alive(stack) -> list[str]:
    hosts = stack["hosts"]
    r = subprocess.run(
        hosts.cmd(hosts.a, [RAGNO, "params", "--list", "--timeout", "2"]),
        env=stack["env"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


def test_vision_cannot_move_the_joints_nor_set_the_gait(stack):
    robot, endpoint = stack["robot"], stack["endpoint"]
    hosts = stack["hosts"]
    env = {**stack["env"], "RAGNO_SECURE_ROLE": "vision", "PROBE_LINGER_S": "8"}
    attack = subprocess.Popen(
        hosts.cmd(hosts.b, [sys.executable, PROBE, "attack", robot, endpoint, "3"]),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = attack.stdout.readline()
    alive = _alive(stack)  # while the attack's token on alive/planner is declared
    rest, err = attack.communicate(timeout=60)
    assert attack.returncode == 0 and line, err[-2000:]
    out = json.loads(line)
    assert {"sim", "gait", "vision"} <= set(alive), alive  # its own token is seen
    assert "planner" not in alive, alive
    assert "error" not in out, out
    assert out["applied_seq_max"] < out["attack_seq_from"], out  # no command of its own
    assert out["moved_m"] < STILL_M, out
    assert out["param_replies"] == 0, out  # the query never reached the gait
    gait = subprocess.run(
        stack["hosts"].cmd(stack["hosts"].a, [RAGNO, "params", "gait", "--timeout", "5"]),
        env=stack["env"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert gait.returncode == 0, gait.stderr
    assert json.loads(gait.stdout)["step_height"] != 0.05
    router = stack["procs"]["router"]
    key = f"ragno/{robot}/"
    assert wait_until(
        lambda: f"role 'vision' may not put on {key}cmd/joints" in router.output(), 5
    ), router.output()[-3000:]
    assert f"role 'vision' may not query on {key}params/gait" in router.output()


def test_the_stack_walks_in_secure_mode_across_two_hosts(stack):
    out = _probe(stack, ["walk", stack["robot"], stack["endpoint"], "6"], "run")
    assert out["x0"] is not None, "no pose from the sim on host A"
    assert out["x1"] - out["x0"] > 0.2, (out, stack["procs"]["gait"].output()[-2000:])
    gait = stack["procs"]["gait"].output()
    assert "mode=client" in gait and "tls/" in gait
