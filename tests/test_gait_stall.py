"""A stall (ticks the gait missed, the robot holding its last command) pauses the plan."""

from __future__ import annotations

import numpy as np
import pytest
from kinsim import KinematicWalk

from ragno.gait import GaitSettings
from ragno.gait.engine import STALL_PERIODS

DT = 0.02


def _walking(gait: str, until: float) -> KinematicWalk:
    w = KinematicWalk(GaitSettings(gait=gait), dt=DT)
    return w.run(until, [(0.0, {"velocity": (0.06, 0.0, 0.05)})])


@pytest.mark.parametrize("gait,at,missed", [("tripod", 2.13, 20), ("wave", 3.41, 9)])
def test_after_a_stall_the_plan_goes_on_from_where_it_stopped(gait, at, missed):
    a = _walking(gait, at)
    b = a.copy()
    assert a.eng.sched.swing.any()  # mid-swing: the swing must not jump either
    b.k += missed  # the robot's clock ran on through ticks the gait missed
    ta, tb = a.step(), b.step()
    np.testing.assert_allclose(tb.feet, ta.feet, atol=1e-9)
    np.testing.assert_allclose(tb.q, ta.q, atol=1e-9)
    assert (tb.swing == ta.swing).all()
    # and on: the stalled walk is the other one, a stall later
    for _ in range(60):
        ta, tb = a.step(), b.step()
    np.testing.assert_allclose(tb.feet, ta.feet, atol=1e-6)


def test_a_late_tick_is_no_stall_and_the_plan_keeps_the_robots_time():
    a = _walking("tripod", 1.5)
    a.k += STALL_PERIODS - 2  # two periods since the last tick
    a.step()
    assert a.eng._lost == 0.0
    assert a.eng.t_prev == pytest.approx((a.k - 1) * DT)


def test_command_stamps_map_onto_the_plans_time_across_stalls():
    a = _walking("tripod", 1.0)
    t_before = (a.k - 1) * DT  # the last command before the stall
    a.k += 10
    a.step()
    t_after = (a.k - 1) * DT
    lost = 10 * DT
    assert a.eng.plan_time(t_before) == pytest.approx(t_before)
    assert a.eng.plan_time(t_after) == pytest.approx(t_after - lost)
    a.run(a.k * DT + 0.5)
    a.k += 12
    a.step()
    t_late = (a.k - 1) * DT
    assert a.eng.plan_time(t_after) == pytest.approx(t_after - lost)
    assert a.eng.plan_time(t_late) == pytest.approx(t_late - lost - 12 * DT)
