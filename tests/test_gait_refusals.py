"""The gait refuses what it cannot do, with a reason: settings fixed while it runs (rate_hz,
lockstep), an unknown GaitCommand action (issue 16)."""

from __future__ import annotations

import threading

import pytest
from conftest import wait_until
from test_gait_service import Probe, _feed, _wait_alive

from ragno.cli.params import query
from ragno.config import ConfigError
from ragno.msgs import GaitCommand, GaitType, keys


@pytest.mark.slow
def test_settings_fixed_while_running_are_refused(start_service, zsession, robot_name):
    svc = start_service("gait", "--rate-hz", "50")
    _wait_alive(zsession, robot_name, svc)
    for change in ({"rate_hz": 100.0}, {"lockstep": True}):
        (key,) = change
        with pytest.raises(ConfigError, match=f"{key} cannot change while the gait runs"):
            query(zsession, robot_name, "gait", change, 5)
    got = query(zsession, robot_name, "gait", None, 5)["params"]
    assert got["rate_hz"] == 50.0 and got["lockstep"] is False
    # the same values, and live settings beside them, are taken
    got = query(zsession, robot_name, "gait", {"rate_hz": 50.0, "step_height": 0.02}, 5)
    assert got["params"]["step_height"] == 0.02


@pytest.mark.slow
def test_unknown_gait_action_is_refused(start_service, zsession, robot_name):
    svc = start_service("gait")
    _wait_alive(zsession, robot_name, svc)
    probe = Probe(zsession, robot_name)
    stop = threading.Event()
    feeder = _feed(probe, stop)  # commands are applied at ticks, on robot state
    try:
        probe.put(keys.CMD_GAIT, GaitCommand(action=99, gait=GaitType.GAIT_WAVE))
        assert wait_until(lambda: "unknown action 99" in svc.output(), 5), svc.output()
        assert "rejected a gait command" in svc.output()
        # nothing of the refused command was applied
        assert query(zsession, robot_name, "gait", None, 5)["params"]["gait"] == "tripod"
    finally:
        stop.set()
        feeder.join()
        probe.close()
