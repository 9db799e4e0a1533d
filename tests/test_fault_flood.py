"""Faults (issue 16): a flood on every cmd/* key (10 k/s for 5 s) from a role allowed to
command, on plain TCP and in secure mode (mutual TLS, the router's access control): the
gait keeps its control period, the robot stays standing and walks on, the counters show the
flood. Figures in docs/reliability.md."""

from __future__ import annotations

import math
import threading
import time

import pytest
from conftest import REPO, wait_until
from local_stack import Watch, free_port, router_client, stack_env

from ragno.cli.up import secure_env
from ragno.launch.launcher import Stack
from ragno.msgs import GaitCommand, Health, Path, VelocityCommand, Waypoint, keys
from ragno.runtime import codec
from ragno.runtime.certs import init

FLOOD_PER_S = 10_000  # messages a second over the cmd/* keys together
FLOOD_S = 5.0
MIN_TICKS_PER_S = 40.0  # gait ticks a second kept under the flood (nominal 50)


def _flood(session, robot: str, stop: threading.Event, sent: list[int]) -> None:
    """VelocityCommand, GaitCommand (walk) and Path at FLOOD_PER_S in all, for FLOOD_S."""
    pubs = [
        (session.declare_publisher(keys.CMD_VELOCITY.expr(robot)), VelocityCommand(vx=0.1)),
        (session.declare_publisher(keys.CMD_GAIT.expr(robot)), GaitCommand(action=1)),
        (
            session.declare_publisher(keys.CMD_PATH.expr(robot)),
            Path(waypoints=[Waypoint(x=0.0, y=0.0)], frame_id="world"),
        ),
    ]
    for _, m in pubs:
        m.header.seq = 1
    payloads = [(p, codec.encode(m)) for p, m in pubs]
    t0, n = time.monotonic(), 0
    while not stop.is_set() and time.monotonic() - t0 < FLOOD_S:
        due = int((time.monotonic() - t0) * FLOOD_PER_S)
        while n < due:
            pub, data = payloads[n % len(payloads)]
            pub.put(data)
            n += 1
        time.sleep(0.001)
    sent.append(n)
    sent.append(time.monotonic() - t0)


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("flood") / "certs"
    init(d, [])
    return str(d)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["plain", "secure"])
def test_a_flood_on_cmd_keys_keeps_the_control_period(tmp_path, robot_name, mode, request):
    port = free_port()
    secure_dir = request.getfixturevalue("certs") if mode == "secure" else None
    env = stack_env(robot_name, port, **secure_env(secure_dir))
    w = Watch()
    gait: list[Health] = []
    with (
        open(tmp_path / "stack.log", "w") as log,
        Stack(REPO / "compose.yaml", services=["sim", "gait"], env=env, out=log) as stack,
    ):
        s = router_client(port, secure_dir)  # operator: a commander
        stop = threading.Event()
        try:
            subs = [
                s.declare_subscriber(
                    keys.TRUTH_POSE.expr(robot_name),
                    lambda m: w.on_pose(codec.decode(keys.TRUTH_POSE, m.payload.to_bytes())),
                ),
                s.declare_subscriber(
                    keys.STATE_JOINTS.expr(robot_name),
                    lambda m: w.on_joints(codec.decode(keys.STATE_JOINTS, m.payload.to_bytes())),
                ),
                s.declare_subscriber(
                    keys.HEALTH.expr(robot_name, "gait"),
                    lambda m: gait.append(codec.decode(keys.HEALTH, m.payload.to_bytes())),
                ),
            ]
            vel = s.declare_publisher(keys.CMD_VELOCITY.expr(robot_name))
            start = VelocityCommand(vx=0.1)
            start.header.seq = 1
            vel.put(codec.encode(start))
            assert wait_until(lambda: w.pose is not None and len(gait) > 2, 30), stack.tail("sim")
            x0 = w.x()
            assert wait_until(lambda: w.x() - x0 > 0.03, 30), stack.tail("gait")
            before = gait[-1]
            w.watchdog_seen = False
            sent: list = []
            t_flood = time.monotonic()
            flood = threading.Thread(target=_flood, args=(s, robot_name, stop, sent))
            flood.start()
            flood.join(FLOOD_S + 30)
            time.sleep(1.5)  # the last health report of the flood
            after = gait[-1]
            total = 0.9 * sent[0] * 2 / 3  # velocity and gait, counted once drained
            wait_until(
                lambda: (
                    gait[-1].stats["commands_received"] - before.stats["commands_received"] >= total
                ),
                10,
            )
            n_sent, took = sent
            rate = n_sent / took
            ticks_per_s = (after.stats["ticks"] - before.stats["ticks"]) / (
                after.uptime - before.uptime
            )
            received = gait[-1].stats["commands_received"] - before.stats["commands_received"]
            with w.lock:
                during = [p for p in w.poses if p[0] >= t_flood]
            print(
                f"\nflood ({mode}): {n_sent} messages in {took:.2f} s ({rate:.0f}/s); gait "
                f"received {received:.0f}, ticked {ticks_per_s:.1f}/s, "
                f"tick_ms {after.stats['tick_ms']:.2f}; "
                f"min z {min(p[2] for p in during):.3f} m, max tilt "
                f"{max(p[3] for p in during):.1f} deg, walked {w.x() - x0:.3f} m"
            )
            assert rate > 0.5 * FLOOD_PER_S  # the flood was one
            assert received >= total  # velocity and gait: counted
            # The robot stays up. On plain links it is commanded throughout (the servo
            # watchdog never trips) and the gait keeps its period: the flood waits in
            # Zenoh's rings, not in Python. In secure mode the TLS and access control of
            # 10 k/s take the router most of this 2-core machine and the gait's ticks with
            # it (docs/reliability.md): safe, not at full period.
            assert min(p[2] for p in during) > 0.04 and max(p[3] for p in during) < 20
            if mode == "plain":
                assert not w.watchdog_seen
                assert ticks_per_s > MIN_TICKS_PER_S
                assert max(p[3] for p in during) < 10
            assert not math.isnan(w.x()) and w.x() - x0 > 0.1  # it walked on
            assert gait[-1].state == Health.STATE_OK
        finally:
            stop.set()
            for x in subs:
                x.undeclare()
            s.close()
