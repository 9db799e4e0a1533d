"""Tests of ragno.robot.geometry: the one geometry (mounts, frames, masses, stance), conventions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ragno.robot import geometry as robot
from ragno.robot.geometry import LEG_NAMES, ROBOT, leg_base_transform, neutral_stance

MIRROR = np.diag([1.0, -1.0, 1.0])


def test_leg_order_and_sides_follow_the_conventions():
    assert LEG_NAMES == ("lf", "lm", "lr", "rf", "rm", "rr")
    assert [m.name for m in ROBOT.legs] == list(LEG_NAMES)
    assert [m.side for m in ROBOT.legs] == ["left"] * 3 + ["right"] * 3
    assert robot.SIDES == tuple(m.side for m in ROBOT.legs)
    for m in ROBOT.legs:
        y = m.position[1]
        assert (y > 0) if m.side == "left" else (y < 0)  # body y points left
    # front legs ahead of the middle, rear behind (body x forward)
    xs = {m.name: m.position[0] for m in ROBOT.legs}
    assert xs["lf"] > xs["lm"] > xs["lr"] and xs["rf"] > xs["rm"] > xs["rr"]


def test_mounts_are_mirror_symmetric():
    for li, ri in ((0, 3), (1, 4), (2, 5)):
        lm, rm = ROBOT.legs[li], ROBOT.legs[ri]
        np.testing.assert_allclose(lm.position, MIRROR @ np.asarray(rm.position))
        assert lm.yaw == pytest.approx(-rm.yaw)


@pytest.mark.parametrize("i", range(6))
def test_leg_base_frames_are_proper_and_vertical(i):
    t = leg_base_transform(i)
    r = t[:3, :3]
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(r) == pytest.approx(1.0)
    z = r[:, 2]
    # q1 is hip yaw: the base z axis is vertical (up on the right, down on the left)
    np.testing.assert_allclose(z, [0, 0, 1] if ROBOT.legs[i].side == "right" else [0, 0, -1])
    # the leg points along its mount yaw when q1 = 0, away from the body centre
    yaw = ROBOT.legs[i].yaw
    np.testing.assert_allclose(r[:, 0], [math.cos(yaw), math.sin(yaw), 0], atol=1e-15)
    assert np.dot(r[:2, 0], t[:2, 3]) > 0
    np.testing.assert_allclose(t[:3, 3], ROBOT.legs[i].position)
    np.testing.assert_allclose(t[3], [0, 0, 0, 1])
    np.testing.assert_allclose(leg_base_transform(LEG_NAMES[i]), t)


def test_leg_index_errors():
    assert robot.leg_index("rr") == 5 and robot.leg_index(2) == 2
    with pytest.raises(ValueError, match="unknown leg 'xx'"):
        robot.leg_index("xx")
    with pytest.raises(ValueError, match="out of range"):
        robot.leg_index(6)


def test_neutral_stance_is_symmetric_level_and_outside_the_body():
    feet = neutral_stance()
    assert feet.shape == (6, 3)
    np.testing.assert_allclose(feet[:3], feet[3:] @ MIRROR, atol=1e-15)
    np.testing.assert_allclose(feet[:, 2], -ROBOT.stand.foot_drop)
    bx, by, _ = np.asarray(ROBOT.body_size) / 2
    assert np.all((np.abs(feet[:, 0]) > bx) | (np.abs(feet[:, 1]) > by))
    # feet spread enough that the body centre is well inside the six-foot polygon
    assert feet[:, 0].max() > 0.1 and feet[:, 0].min() < -0.1
    assert ROBOT.body_height == pytest.approx(ROBOT.stand.foot_drop + ROBOT.foot_radius)


def test_geometry_and_masses_are_ragno_class():
    leg = ROBOT.leg
    assert (leg.l1, leg.l2, leg.l3, leg.d) == (0.0323, 0.0450, 0.0700, 0.0193)
    assert 1.8 < ROBOT.total_mass < 2.2
    assert len(ROBOT.links) == 3
    servo_count = 6 + 6 * 2  # 6 in the body, 2 carried by each leg
    assert ROBOT.body.mass + 6 * (ROBOT.links[0].mass + ROBOT.links[1].mass) > 0.055 * servo_count
    for part in (ROBOT.body, *ROBOT.links):
        ixx, iyy, izz = part.inertia
        assert part.mass > 0 and min(part.inertia) > 0
        # triangle inequality of principal moments: a physical rigid body
        assert ixx + iyy >= izz and iyy + izz >= ixx and ixx + izz >= iyy
    assert ROBOT.body_size == (0.24, 0.16, 0.05)
    assert 0 < ROBOT.foot_radius < 0.02


def test_link_inertial_mirrors_the_com_for_the_left():
    for j in range(3):
        r, lft = robot.link_inertial(j, "right"), robot.link_inertial(j, "left")
        assert lft.mass == r.mass and lft.inertia == r.inertia
        assert lft.com == (r.com[0], r.com[1], -r.com[2])


def test_camera_looks_forward_from_the_front():
    cam = ROBOT.camera
    assert cam.position[0] >= ROBOT.body_size[0] / 2 - 0.01
    assert cam.position[1] == 0.0
    roll, pitch, yaw = cam.rpy
    assert roll == 0 and yaw == 0 and 0 <= pitch < math.radians(45)
    assert 20 < cam.fovy_deg < 90 and cam.width > cam.height > 0


def test_model_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        ROBOT.foot_radius = 0.1  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        ROBOT.legs[0].yaw = 0.0  # type: ignore[misc]


def test_gait_leg_sets_partition_the_legs():
    a, b = robot.TRIPODS
    assert sorted(a + b) == list(range(6)) and not set(a) & set(b)
    assert sorted(robot.WAVE_ORDER) == list(range(6))
    # each tripod: front and rear of one side, middle of the other
    for tri in robot.TRIPODS:
        sides = [ROBOT.legs[i].side for i in tri]
        assert sorted(sides).count("left") in (1, 2)
    for la, lb in robot.ADJACENT_LEGS:
        assert ROBOT.legs[la].side == ROBOT.legs[lb].side and abs(la - lb) == 1


def test_cached_geometry_is_read_only_and_handed_out_as_copies():
    # computed once from the mounts; callers edit what they get (the gait moves feet)
    assert not robot.NEUTRAL_STANCE.flags.writeable
    assert not robot.BASE_TRANSFORMS.flags.writeable
    with pytest.raises(ValueError):
        robot.NEUTRAL_STANCE[0, 0] = 1.0
    first = neutral_stance()
    first[:] = 0.0
    for get in (robot.leg_base_rotation, leg_base_transform):
        m = get(2)
        m[:] = 0.0
        assert np.any(get(2) != 0.0)
    t = robot.leg_base_transforms()
    t[:] = 0.0
    assert np.any(neutral_stance() != 0.0)
    np.testing.assert_array_equal(robot.leg_base_transforms(), robot.BASE_TRANSFORMS)


def test_cached_geometry_is_what_the_mounts_give():
    # the same formulas as before the cache, bit for bit
    for i, m in enumerate(ROBOT.legs):
        c, s = math.cos(m.yaw), math.sin(m.yaw)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        rot = rz @ np.diag([1.0, -1.0, -1.0]) if m.side == "left" else rz
        np.testing.assert_array_equal(robot.leg_base_rotation(i), rot)
        np.testing.assert_array_equal(robot.leg_base_rotation(m.name), rot)
        t = leg_base_transform(i)
        np.testing.assert_array_equal(t[:3, :3], rot)
        np.testing.assert_array_equal(t[:3, 3], m.position)
        np.testing.assert_array_equal(t[3], [0, 0, 0, 1])
        p = robot.stance_point_base(m.side)
        np.testing.assert_array_equal(neutral_stance()[i], rot @ p + np.asarray(m.position))
