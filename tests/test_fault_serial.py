"""Faults (issue 16): the serial link lost and back while the gait drives the robot through
the bridge: the robot's watchdog holds, the bridge reconnects, pushes its configuration
again and the servo orders resume. The robot is tests/virtual_robot.py on a real pty (the
firmware's rules); the pty closes under the bridge and a fresh one comes back at the same
path. Figures in docs/reliability.md."""

from __future__ import annotations

import time

import pytest
from conftest import wait_until

# robot and listen: test_bridge's fixtures (a virtual robot on a pty; what the bridge publishes)
from test_bridge import listen, robot, start_bridge  # noqa: F401

from ragno.cli.params import alive
from ragno.link import protocol as sp
from ragno.msgs import Health

LOST_S = 1.0  # the link is gone this long


@pytest.mark.slow
def test_serial_link_lost_and_back(start_service, robot, listen, zsession, robot_name):  # noqa: F811
    bridge = start_bridge(start_service, robot, listen)
    gait = start_service("gait")
    assert wait_until(lambda: "gait" in alive(zsession, robot_name, 0.5), 20), gait.output()
    refs = lambda: len(robot.orders(sp.SetRefs))  # noqa: E731
    n = refs()
    assert wait_until(lambda: refs() > n + 20, 10), gait.output() + bridge.output()
    assert not robot.watchdog
    configs = len(robot.orders(sp.Config))

    t_lost = time.monotonic()
    robot.disappear()
    assert wait_until(lambda: robot.watchdog, 5), "the robot's watchdog did not hold"
    t_hold = time.monotonic() - t_lost
    h = listen.health(lambda m: m.state == Health.STATE_ERROR and str(robot.link) in m.detail)
    assert h is not None, bridge.output()
    time.sleep(max(0.0, LOST_S - (time.monotonic() - t_lost)))

    t_back = time.monotonic()
    robot.reappear()
    n = refs()
    assert wait_until(lambda: refs() > n + 5 and not robot.watchdog, 10), bridge.output()
    t_resume = time.monotonic() - t_back
    assert len(robot.orders(sp.Config)) > configs  # its configuration pushed again
    h = listen.health(lambda m: m.state == Health.STATE_OK and m.stats.get("reconnects") == 1)
    assert h is not None, bridge.output()
    assert gait.proc.poll() is None and bridge.proc.poll() is None
    print(
        f"\nserial link lost {LOST_S:g} s: the robot's watchdog held {t_hold:.2f} s after the "
        f"loss; servo orders again {t_resume:.2f} s after the link came back"
    )
