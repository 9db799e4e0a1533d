"""`ragno run`'s loop over a run: the goal judged on every truth pose, however seldom it looks."""

from __future__ import annotations

from types import SimpleNamespace

from ragno.experiment.metrics import Recorder
from ragno.msgs import BodyPose


def _pose(rec: Recorder, t: float, x: float) -> None:
    msg = BodyPose(x=x)
    msg.header.stamp.FromNanoseconds(int(round(t * 1e9)))
    rec.on_pose(msg)


def test_the_goal_is_judged_on_every_pose_since_the_last_look():
    """A lockstep run's loop looks at its progress every few ticks: a robot that passed
    through the goal's tolerance between two looks has reached it, at the first such pose."""
    goal = SimpleNamespace(x=1.0, y=0.0)
    rec = Recorder()
    _pose(rec, 0.00, 0.5)
    assert rec.goal_reached_at(goal) is None
    for k, x in enumerate((0.85, 0.95, 1.05, 1.15, 1.25)):  # in and out before the next look
        _pose(rec, 0.02 * (k + 1), x)
    assert rec.goal_reached_at(goal) == 0.04
    _pose(rec, 0.12, 1.0)
    assert rec.goal_reached_at(goal) == 0.04  # the first stays
    assert rec.first_reached(goal) == 0.04
    assert Recorder().goal_reached_at(None) is None
