"""The console's pieces without a stack: requests, the lease, the dead-man, files, prediction."""

from __future__ import annotations

import math
import time

import pytest
from ragno.services.console.operator import Client, CommandError, Operator, twist, waypoints
from ragno.services.console.steps import DIRECTIONS, ShortStep, StepError, parse_step, pose_error
from ragno.services.console.web import _static

from ragno.msgs import GaitCommand


class FakePublishers:
    """Records what the operator publishes (a unit test of the operator alone)."""

    def __init__(self):
        self.sent: list[tuple] = []
        self.last_velocity = None

    def put_velocity(self, v, stamp=None):
        self.sent.append(("velocity", v))
        self.last_velocity = v

    def put_gait(self, action, gait=None, stamp=None):
        self.sent.append(("gait", action))

    def put_path(self, pts):
        self.sent.append(("path", pts))

    def held_after_now(self):
        return None


A, B = Client(1, "10.0.0.1"), Client(2, "10.0.0.2")


def test_parse_step_takes_good_requests_and_names_the_bad_field():
    s = parse_step({"direction": "forward-left", "steps": 3, "gait": "ripple", "speed": 0.5})
    assert s == ShortStep("forward-left", 3, "ripple", 0.5)
    vx, vy, wz = s.velocity()
    assert vx == pytest.approx(vy) and vx > 0 and wz == 0
    assert ShortStep("turn-right", 1, "tripod").velocity()[2] < 0
    for bad, word in [
        ({"direction": "up", "steps": 1, "gait": "tripod"}, "direction"),
        ({"direction": "back", "steps": 0, "gait": "tripod"}, "steps"),
        ({"direction": "back", "steps": 2.5, "gait": "tripod"}, "steps"),
        ({"direction": "back", "steps": True, "gait": "tripod"}, "steps"),
        ({"direction": "back", "steps": 2, "gait": "gallop"}, "gait"),
        ({"direction": "back", "steps": 2, "gait": "wave", "speed": 3}, "speed"),
        ({"direction": "back", "steps": 2, "gait": "wave", "speed": "fast"}, "speed"),
        ("forward", "object"),
    ]:
        with pytest.raises(StepError, match=word):
            parse_step(bad)


def test_every_direction_is_a_unit_twist():
    for name, (ux, uy, uw) in DIRECTIONS.items():
        assert math.hypot(ux, uy) + abs(uw) == pytest.approx(1.0), name


def test_pose_error_wraps_the_heading():
    d, dyaw = pose_error((1.0, 0.0, math.pi - 0.01), (1.0, 0.003, -math.pi + 0.01))
    assert d == pytest.approx(0.003) and dyaw == pytest.approx(-0.02)


def test_drive_and_path_commands_are_checked():
    assert twist({"vx": 0.1, "wz": -0.3}) == (0.1, 0.0, -0.3)
    for bad in ({"vx": 5}, {"vy": "x"}, {"wz": float("nan")}, {"vx": True}):
        with pytest.raises(CommandError):
            twist(bad)
    assert waypoints({"waypoints": [[1, 2], [3.5, -1]]}) == [(1.0, 2.0), (3.5, -1.0)]
    for bad in ({"waypoints": []}, {"waypoints": [[1]]}, {"waypoints": [[1, 1e6]]}, {}):
        with pytest.raises(CommandError):
            waypoints(bad)


def test_one_operator_at_a_time_and_the_estop_is_everyones():
    pubs = FakePublishers()
    op = Operator(pubs, deadman_s=0.3)
    with pytest.raises(CommandError, match="take the controls"):
        op.drive(A, (0.1, 0, 0))
    op.take(A)
    with pytest.raises(CommandError, match="is driving"):
        op.take(B)
    with pytest.raises(CommandError, match="take the controls"):
        op.drive(B, (0.1, 0, 0))
    op.drive(A, (0.1, 0, 0))
    assert ("gait", GaitCommand.ACTION_WALK) in pubs.sent and pubs.last_velocity == (0.1, 0, 0)
    op.estop(B)  # a watcher may stop the robot
    assert pubs.last_velocity == (0, 0, 0) and ("gait", GaitCommand.ACTION_STOP) in pubs.sent
    with pytest.raises(CommandError, match="emergency stop"):
        op.drive(A, (0.1, 0, 0))
    with pytest.raises(CommandError, match="only the operator"):
        op.resume(B)
    op.resume(A)
    op.disconnected(A)
    assert op.holder is None
    op.take(B)


def test_the_dead_man_stops_a_drive_that_is_not_repeated():
    pubs = FakePublishers()
    op = Operator(pubs, deadman_s=0.1)
    op.take(A)
    op.drive(A, (0.1, 0.0, 0.2))
    op.tick()
    assert pubs.last_velocity == (0.1, 0.0, 0.2) and op.mode == "drive"
    time.sleep(0.15)
    op.tick()
    assert pubs.last_velocity == (0.0, 0.0, 0.0) and op.mode == "idle"
    n = len(pubs.sent)
    op.tick()  # stopped: nothing more is sent
    assert len(pubs.sent) == n


def test_a_path_goes_to_the_planner_and_a_stop_clears_it():
    pubs = FakePublishers()
    op = Operator(pubs, deadman_s=0.3)
    op.take(A)
    op.start_path(A, [(1.0, 0.0), (1.0, 1.0)])
    assert ("path", [(1.0, 0.0), (1.0, 1.0)]) in pubs.sent and op.mode == "path"
    with pytest.raises(CommandError, match="path is running"):
        op.drive(A, (0.1, 0, 0))
    op.stop(A)
    assert pubs.sent[-2:] == [("path", []), ("velocity", (0.0, 0.0, 0.0))]


def test_static_files_only_from_the_page_folder():
    assert _static("/").body.startswith(b"<!doctype html>")
    assert b"WebSocket" in _static("/console.js").body
    for bad in ("/../main.py", "/main.py", "/static/../web.py", "/%2e%2e/web.py", "/nothing.js"):
        assert _static(bad) is None, bad


def test_prediction_walks_ahead_on_the_mujoco_robot():
    from ragno.services.console.predict import Predictor

    from ragno.scenario import parse_scenario
    from ragno.twin.settings import DEFAULT_SCENARIO

    p = Predictor(parse_scenario(DEFAULT_SCENARIO))
    pred = p.run(ShortStep("left", 1, "tripod"), (0.3, -0.2, math.pi / 2))
    # left of a robot facing +y is -x: one tripod cycle at 0.12 m/s (84 mm) and the
    # deceleration after it
    dx, dy = pred.end[0] - pred.start[0], pred.end[1] - pred.start[1]
    assert -0.13 < dx < -0.04 and abs(dy) < 0.02, pred.end
    assert abs(pred.end[2] - math.pi / 2) < math.radians(3)
    assert pred.min_margin > 0.005 and not pred.collisions and not pred.fell
    assert len(pred.feet) == 6 and len(pred.margins) > 5


def test_a_stop_is_repeated_after_commands_held_for_later_ticks():
    """Lockstep: a short step's commands wait at the gait for their stamps; an e-stop
    sent before them must come again after them, or the held walk would undo it."""
    from ragno.services.console.operator import Publishers

    class Put:
        def __init__(self):
            self.got = []

        def put(self, msg, stamp=None):
            self.got.append((type(msg).__name__, stamp))

    t = {"now": 10.0}
    vel, gait, path = Put(), Put(), Put()
    pubs = Publishers(vel, gait, path, lambda: t["now"])
    op = Operator(pubs, deadman_s=0.3)
    pubs.put_gait(GaitCommand.ACTION_WALK, "tripod", stamp=11.0)
    pubs.put_velocity((0.1, 0.0, 0.0), stamp=11.1)
    op.estop(A)
    assert vel.got[-2:] == [("VelocityCommand", 10.0), ("VelocityCommand", 11.1)]
    assert gait.got[-2:] == [("GaitCommand", 10.0), ("GaitCommand", 11.1)]
    t["now"] = 12.0  # nothing held any more: one stop
    n = len(vel.got)
    op.estop(A)
    assert len(vel.got) == n + 1


def test_the_page_gets_the_planners_occupied_cells():
    from ragno.services.console.live import LiveState

    from ragno.msgs import OccupancyGrid

    grid = OccupancyGrid(resolution=0.05, width=3, height=2, origin_x=1.0, origin_y=-1.0)
    grid.occupancy = bytes([255, 0, 200, 250, 255, 10])  # two occupied, one climbable
    grid.climbable = bytes([0, 0, 0, 1, 0, 0])
    m = LiveState._map({"map": (grid, 0.0)})
    assert m == {"cell": 0.05, "cells": [[1.125, -0.975, 0], [1.025, -0.925, 1]]}
    assert LiveState._map({}) is None
