"""A service started twice for the same robot (issue 16, faults): the second says so and
exits 2; the first runs on. Another robot's service of the same name starts."""

from __future__ import annotations

import pytest
from conftest import wait_until

from ragno.cli.params import alive, query


@pytest.mark.slow
def test_a_second_gait_for_the_same_robot_says_so_and_exits(start_service, zsession, robot_name):
    first = start_service("gait")
    assert wait_until(lambda: "gait" in alive(zsession, robot_name, 0.5), 15), first.output()
    second = start_service("gait")
    assert wait_until(lambda: second.proc.poll() is not None, 20), second.output()
    assert second.proc.returncode == 2, second.output()
    assert f"gait is already running for robot {robot_name!r}" in second.output()
    assert first.proc.poll() is None
    assert query(zsession, robot_name, "gait", None, 5)["params"]["gait"] == "tripod"
    other = start_service("gait", env={"RAGNO_ROBOT": robot_name + "b"})
    assert wait_until(lambda: "gait" in alive(zsession, robot_name + "b", 0.5), 15), other.output()
