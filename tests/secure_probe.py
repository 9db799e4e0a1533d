"""A client of a secure router, run by tests/test_secure_netns.py on one of its hosts.

    secure_probe.py connect ENDPOINT [CA CERT KEY]  try a session: prints {"open": bool}
    secure_probe.py walk ROBOT ENDPOINT SECONDS     cmd/velocity vx=0.1 (RAGNO_SECURE_ROLE)
    secure_probe.py attack ROBOT ENDPOINT SECONDS   joint commands and a gait parameter set

Walk and attack print one JSON line: the pose before and after (truth/pose), how many
poses came, and for the attack whether its joint commands and its parameter set got
through (a subscriber of cmd/joints on the same session would see only its own puts, so
the sim's `command_seq` in state/joints tells).
"""

from __future__ import annotations

import json
import os
import sys
import time

import zenoh

from ragno.msgs import JointCommand, VelocityCommand, keys
from ragno.robot.kinematics import JOINT_LIMITS_18
from ragno.runtime import codec
from ragno.runtime.options import NodeOptions, open_session

POSE_WAIT_S = 60.0
PERIOD_S = 0.02
# The attack lifts every joint this far from where it is: a move anyone would see.
ATTACK_OFFSET_RAD = 0.3
IMPERSONATED = "planner"  # a service the attack claims to be (not running in the test)


def _connect(endpoint: str, files: list[str]) -> None:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if files:
        ca, cert, key = files
        tls = {"root_ca_certificate": ca, "connect_certificate": cert}
        tls.update(connect_private_key=key, enable_mtls=True)
        conf.insert_json5("transport/link/tls", json.dumps(tls))
    try:
        zenoh.open(conf).close()
        print(json.dumps({"open": True}))
    except zenoh.ZError as exc:
        print(json.dumps({"open": False, "error": str(exc)[:300]}))


def _session(robot: str, endpoint: str):
    opts = NodeOptions(
        robot=robot,
        mode="client",
        connect=[endpoint],
        secure_dir=os.environ["RAGNO_SECURE_DIR"],
        role=os.environ["RAGNO_SECURE_ROLE"],
    )
    opts.check()
    return open_session(opts)


def _watch(s, robot: str) -> tuple[list, list]:
    poses, states = [], []
    s.declare_subscriber(
        keys.TRUTH_POSE.expr(robot),
        lambda m: poses.append(codec.decode(keys.TRUTH_POSE, m.payload.to_bytes())),
    )
    s.declare_subscriber(
        keys.STATE_JOINTS.expr(robot),
        lambda m: states.append(codec.decode(keys.STATE_JOINTS, m.payload.to_bytes())),
    )
    t_end = time.monotonic() + POSE_WAIT_S
    while not (poses and states) and time.monotonic() < t_end:
        time.sleep(0.1)
    return poses, states


def _walk(robot: str, endpoint: str, seconds: float) -> None:
    s = _session(robot, endpoint)
    poses, _ = _watch(s, robot)
    pub = s.declare_publisher(keys.CMD_VELOCITY.expr(robot))
    x0 = poses[-1].x if poses else None
    cmd = VelocityCommand(vx=0.1)
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        cmd.header.seq += 1
        pub.put(codec.encode(cmd))
        time.sleep(0.1)
    print(json.dumps({"x0": x0, "x1": poses[-1].x if poses else None, "n": len(poses)}))
    s.close()


def _away(q: float, lo: float, hi: float) -> float:
    """ATTACK_OFFSET_RAD from q, towards the farther joint limit (a valid command)."""
    return q + ATTACK_OFFSET_RAD if hi - q > q - lo else q - ATTACK_OFFSET_RAD


def _attack(robot: str, endpoint: str, seconds: float) -> None:
    s = _session(robot, endpoint)
    poses, states = _watch(s, robot)
    if not poses or not states:
        print(json.dumps({"error": "no pose or joint state from the robot", "n": len(poses)}))
        return
    p0 = poses[-1]
    # Claim to be a service that is not running: nobody may see this token.
    token = s.liveliness().declare_token(keys.ALIVE.expr(robot, IMPERSONATED))
    own = s.liveliness().declare_token(keys.ALIVE.expr(robot, "vision"))  # allowed: the control
    pub = s.declare_publisher(keys.CMD_JOINTS.expr(robot))
    seq = 10**9  # far beyond the gait's own sequence numbers
    now = zip(states[-1].position, JOINT_LIMITS_18, strict=True)
    target = [_away(q, lo, hi) for q, (lo, hi) in now]
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        seq += 1
        cmd = JointCommand(position=target)
        cmd.header.seq = seq
        pub.put(codec.encode(cmd))
        time.sleep(PERIOD_S)
    replies = list(
        s.get(keys.PARAMS.expr(robot, "gait"), payload=json.dumps({"step_height": 0.05}))
    )
    p1 = poses[-1]
    out = {
        "moved_m": ((p1.x - p0.x) ** 2 + (p1.y - p0.y) ** 2 + (p1.z - p0.z) ** 2) ** 0.5,
        "applied_seq_max": max(st.command_seq for st in states),
        "attack_seq_from": 10**9,
        "param_replies": len(replies),
        "n": len(poses),
    }
    print(json.dumps(out), flush=True)
    time.sleep(float(os.environ.get("PROBE_LINGER_S", "0")))  # the token stays meanwhile
    token.undeclare()
    own.undeclare()
    s.close()


def main(argv: list[str]) -> int:
    what = argv[0]
    if what == "connect":
        _connect(argv[1], argv[2:])
    elif what == "walk":
        _walk(argv[1], argv[2], float(argv[3]))
    elif what == "attack":
        _attack(argv[1], argv[2], float(argv[3]))
    else:
        print(__doc__, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
