"""The legs' vertical reach model (ragno.robot.reach) against the IK it is built on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ragno.robot import kinematics, reach
from ragno.robot.geometry import ROBOT


def _body_point(h, pitch, xy, z):
    r = kinematics.rpy_matrix(np.array([0.0, pitch, 0.0]))
    return (np.array([xy[0], xy[1], z + ROBOT.foot_radius]) - np.array([0.0, 0.0, h])) @ r


@pytest.mark.parametrize("h,pitch_deg", [(0.073, 0), (0.09, -10), (0.06, 12)])
def test_band_edges_are_the_ik_limits(h, pitch_deg):
    pitch = math.radians(pitch_deg)
    b = reach.band(h, pitch)
    xy = reach.feet_xy(pitch)
    for i in range(6):
        for z, inside in ((b.lo[i], True), (b.hi[i], True), (b.lo[i] - 0.002, False)):
            feet = kinematics.feet_body(kinematics.standing_joints())
            feet[i] = _body_point(h, pitch, xy[i], z)
            _, ok = kinematics.joints_from_feet_body(feet, raise_on_error=False)
            assert bool(ok[i]) is inside, (i, z)
        feet[i] = _body_point(h, pitch, xy[i], b.hi[i] + 0.002)
        assert not kinematics.joints_from_feet_body(feet, raise_on_error=False)[1][i]


def test_level_body_at_standing_height_lifts_about_40_mm_and_cannot_climb_8_cm():
    h = ROBOT.body_height
    up = reach.highest_step(h)
    assert 0.035 < up < 0.045
    # no level posture from which a front foot stands 8 cm up with the others below
    assert all(math.isnan(s) or s < 0.08 for s in (reach.highest_step(x) for x in reach.HEIGHTS))


def test_pitching_nose_up_raises_the_front_reach_and_lowers_the_rear():
    h = 0.08
    level = reach.highest_step(h, 0.0, reach.FRONT)
    up = reach.highest_step(h, math.radians(-10), reach.FRONT)
    rear = reach.highest_step(h, math.radians(-10), reach.REAR)
    assert up > level + 0.02 and rear < level - 0.02


@pytest.mark.parametrize("step", [0.03, 0.05, 0.08, -0.05])
def test_climb_posture_reaches_the_step_with_clearance(step):
    p = reach.climb_posture(step)
    assert p is not None
    need = step + math.copysign(reach.CLEARANCE, step)
    assert (p.reach >= need) if step > 0 else (p.reach <= need)
    assert reach.body_clearance(p.h, p.pitch) >= reach.CLEARANCE
    if step > 0.05:
        assert p.pitch < 0  # nose up for a high step
    got = reach.highest_step(p.h, p.pitch) if step > 0 else reach.deepest_step(p.h, p.pitch)
    assert got == pytest.approx(p.reach)


def test_an_unreachable_step_has_no_posture():
    assert reach.climb_posture(0.2) is None
    assert reach.climb_posture(-0.2) is None
