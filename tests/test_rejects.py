"""Rejected messages show (issue 16): a flood of malformed messages degrades a service's
health (OK again once it stops), and a payload over its key's max_bytes is refused before
it is copied or parsed."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh
from conftest import wait_until

from ragno.cli.params import alive
from ragno.msgs import Health, JointCommand, keys
from ragno.robot import kinematics
from ragno.runtime import codec
from ragno.runtime.rejects import DEGRADED_PER_S, RejectRate

FLOOD_PER_S = 2000  # malformed messages a second, far over DEGRADED_PER_S
BIG = 10 * 1024 * 1024  # the 10 MB message


def test_reject_rate_in_words():
    rr = RejectRate(limit_per_s=50)
    assert rr.update({}, 0.0) == ""
    assert rr.update({"k": 20}, 1.0) == ""  # 20/s: a stray sender
    assert rr.update({"k": 1020}, 2.0) == "rejecting 1000 messages/s on k"
    assert rr.update({"k": 1030}, 3.0) == ""


def test_a_payload_over_its_keys_bound_is_refused_unparsed():
    assert keys.CMD_JOINTS.max_bytes == 65536 and keys.CAMERA_IMAGE.max_bytes > 1 << 20
    cmd = JointCommand(position=kinematics.standing_joints().tolist())
    cmd.header.stamp.FromNanoseconds(1)
    assert len(codec.decode(keys.CMD_JOINTS, cmd.SerializeToString()).position) == 18
    with pytest.raises(codec.MessageError, match="more than the key's 65536"):
        codec.decode(keys.CMD_JOINTS, b"\x00" * BIG, key="k")
    assert all(k.max_bytes > 0 for k in keys.ALL)


def _health_watch(zsession, robot: str, service: str):
    seen: list[Health] = []

    def on(sample) -> None:
        seen.append(codec.decode(keys.HEALTH, sample.payload.to_bytes()))

    sub = zsession.declare_subscriber(keys.HEALTH.expr(robot, service), on)
    return seen, sub


@pytest.mark.slow
def test_a_flood_of_malformed_messages_degrades_health(start_service, zsession, robot_name):
    svc = start_service("reflex")
    assert wait_until(lambda: "reflex" in alive(zsession, robot_name, 0.5), 15), svc.output()
    seen, sub = _health_watch(zsession, robot_name, "reflex")
    assert wait_until(lambda: seen and seen[-1].state == Health.STATE_OK, 5), svc.output()
    pub = zsession.declare_publisher(keys.CMD_JOINTS.expr(robot_name))
    stop = threading.Event()

    def flood():
        while not stop.is_set():
            for _ in range(FLOOD_PER_S // 100):
                pub.put(b"\xff\xff\xff")  # not a JointCommand
            time.sleep(0.01)

    th = threading.Thread(target=flood, daemon=True)
    th.start()
    try:
        assert wait_until(lambda: seen[-1].state == Health.STATE_DEGRADED, 6), svc.output()
        assert "messages/s on" in seen[-1].detail and "cmd/joints" in seen[-1].detail
        assert sum(seen[-1].rejected.values()) > DEGRADED_PER_S
    finally:
        stop.set()
        th.join()
    assert wait_until(lambda: seen[-1].state == Health.STATE_OK, 6), svc.output()
    assert seen[-1].detail == ""
    time.sleep(1.1)  # past the once-a-second rejection log of the key
    big = zsession.declare_publisher(
        keys.CMD_JOINTS.expr(robot_name), congestion_control=zenoh.CongestionControl.BLOCK
    )
    big.put(b"\x00" * BIG)  # one oversized message: refused and counted too
    assert wait_until(lambda: "more than the key's 65536" in svc.output(), 5), svc.output()
    sub.undeclare()
    pub.undeclare()
    big.undeclare()
