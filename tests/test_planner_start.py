"""A path is not followed before the gait has stood up: its gait/phase says when it has."""

from __future__ import annotations

import logging

import numpy as np
from ragno.services.gait.outputs import phase_message
from ragno.services.planner.loops import GaitReady

from ragno.gait import GaitEngine, GaitSettings, Sensors
from ragno.msgs import GaitPhase
from ragno.robot import kinematics
from ragno.robot.geometry import neutral_stance
from ragno.runtime.endpoints import Latest


def test_the_gait_says_it_stands_up_until_it_walks_a_command():
    eng = GaitEngine(GaitSettings())
    feet = neutral_stance()
    feet[:, 2] = -0.045  # lying low, as a robot put down: it rises to its body height first
    q = kinematics.joints_from_feet_body(feet)
    eng.set_velocity(0.1, 0.0, 0.0)  # commanded from the first tick
    seen = []
    for k in range(200):
        out = eng.step(0.02 * k, Sensors(joints=q, contacts=np.ones(6, bool)))
        seen.append((out.standing_up, eng.sched.stepping))
        q = out.q
        assert phase_message(out).standing_up == out.standing_up
    ups = [u for u, _ in seen]
    assert ups[0] and ups[5], seen[:6]  # rising
    first_step = next(k for k, (_, stepping) in enumerate(seen) if stepping)
    assert all(ups[:first_step]) and not any(ups[first_step:]), (first_step, ups)
    assert 10 < first_step < 150  # it rose for a while, then walked
    # before the first joint state: standing up too (a hold)
    assert GaitEngine(GaitSettings()).step(0.0, Sensors()).standing_up


class _Node:
    def __init__(self):
        self.phase = Latest()

    def latest(self, spec):
        return self.phase


def test_a_path_waits_while_the_gait_stands_up_and_without_its_phase(caplog):
    node = _Node()
    ready = GaitReady(node, logging.getLogger("planner-test"))
    with caplog.at_level(logging.INFO, "planner-test"):
        assert not ready()  # no gait/phase yet
        node.phase.set(GaitPhase(standing_up=True))
        assert not ready()
        node.phase.set(GaitPhase(standing_up=False))
        assert ready() and ready()
    assert ready.waits == 2
    logs = [r.getMessage() for r in caplog.records]
    assert logs == [
        "waiting for the gait to stand up before following the path",
        "the gait is ready: following the path",
    ]


def _pose(t: float, x: float = 0.0):
    from ragno.msgs import BodyPose

    p = BodyPose(x=x)
    p.header.stamp.FromNanoseconds(int(round(t * 1e9)))
    return p


def _pilot(still: float):
    from ragno.services.planner.pilot import Pilot
    from ragno.services.planner.settings import PlannerSettings

    from ragno.msgs import Path, Waypoint

    pilot = Pilot(PlannerSettings(start_still_s=still), logging.getLogger("planner-test"))
    return pilot, Path(waypoints=[Waypoint(x=1.0, y=0.0)])


def test_a_path_from_the_first_tick_waits_standing_for_the_gyro_bias(caplog):
    pilot, path = _pilot(1.0)
    pilot.on_path(path)
    with caplog.at_level(logging.INFO, "planner-test"):
        for k in range(15):
            t = 0.1 * k
            pilot.on_pose(_pose(t))
            cmd = pilot.tick(_pose(t), t, avoid=False)
            assert (cmd.vx > 0) == (t >= 1.0 - 1e-9), (t, cmd)
    assert "standing 1.0 s for the gyro's bias" in caplog.text
    # a path that comes after the robot stood that long is followed at once
    pilot, path = _pilot(1.0)
    pilot.on_pose(_pose(0.0))
    pilot.on_path(path)
    assert pilot.tick(_pose(1.5), 1.5, avoid=False).vx > 0
    # 0: at once
    pilot, path = _pilot(0.0)
    pilot.on_path(path)
    pilot.on_pose(_pose(0.0))
    assert pilot.tick(_pose(0.0), 0.0, avoid=False).vx > 0
