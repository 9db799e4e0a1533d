"""Tests of ragno.robot.stability: support polygon, margin, CoM, adjacent-leg collision check."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ragno.robot import kinematics as kin
from ragno.robot import stability as stab
from ragno.robot.geometry import ROBOT, SIDES, TRIPODS, leg_base_transform, link_inertial

SQUARE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0], [0.2, 0.7, 0]])


# ----------------------------------------------------------------- support polygon
def test_support_polygon_is_the_ccw_hull():
    hull = stab.support_polygon(SQUARE)
    assert len(hull) == 4
    assert {tuple(p) for p in hull} == {(0, 0), (1, 0), (1, 1), (0, 1)}
    x, y = hull[:, 0], hull[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area == pytest.approx(1.0)  # positive: counter-clockwise
    # contact mask drops feet; collinear midpoints are not vertices
    tri = stab.support_polygon(SQUARE, contact=[1, 1, 0, 1, 0, 0])
    assert len(tri) == 3
    line = stab.support_polygon([[0, 0], [1, 0], [2, 0], [0.5, 0]])
    assert len(line) == 2


@pytest.mark.parametrize(
    "point, expected",
    [
        ((0.5, 0.5), 0.5),
        ((0.9, 0.5), 0.1),
        ((0.5, 0.0), 0.0),
        ((1.5, 0.5), -0.5),
        ((2.0, 2.0), -math.sqrt(2)),
        ((-0.3, 0.5), -0.3),
    ],
)
def test_margin_of_the_unit_square(point, expected):
    assert stab.polygon_margin(point, SQUARE) == pytest.approx(expected, abs=1e-12)


def test_margin_of_a_triangle_and_degenerate_supports():
    tri = np.array([[0, 0], [4, 0], [0, 3]])
    # incentre of the 3-4-5 triangle, inradius 1
    assert stab.polygon_margin((1, 1), tri) == pytest.approx(1.0)
    assert stab.polygon_margin((1, 1), tri[:2]) == -np.inf  # two feet: no area
    assert stab.polygon_margin((1, 1), SQUARE, contact=[1, 1, 0, 0, 0, 0]) == -np.inf
    # three collinear feet: zero area, margin 0 on the segment, negative off it
    line = np.array([[0, 0], [1, 0], [2, 0]])
    assert stab.polygon_margin((1, 0), line) == pytest.approx(0.0)
    assert stab.polygon_margin((1, 0.2), line) == pytest.approx(-0.2)
    same = np.zeros((3, 2))
    assert stab.polygon_margin((1, 0), same) == -np.inf


def test_margin_is_batched_over_points_feet_and_masks():
    pts = np.array([[0.5, 0.5], [0.9, 0.5], [1.5, 0.5]])
    m = stab.polygon_margin(pts, SQUARE)
    np.testing.assert_allclose(m, [0.5, 0.1, -0.5])
    feet = np.broadcast_to(SQUARE, (2, 3, 6, 3))
    contact = np.ones((2, 3, 6), bool)
    contact[1, :, 2] = False  # drop (1, 1): triangle (0,0) (1,0) (0,1)
    m = stab.polygon_margin(pts, feet, contact)
    assert m.shape == (2, 3)
    np.testing.assert_allclose(m[0], [0.5, 0.1, -0.5])
    assert m[1, 0] == pytest.approx(0.0)  # (0.5, 0.5) on the hypotenuse
    assert m[1, 1] == pytest.approx(-0.4 / math.sqrt(2))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(3, 6))
def test_margin_matches_opencv_point_polygon_test(seed, n):
    rng = np.random.default_rng(seed)
    feet = rng.uniform(-1, 1, size=(n, 2))
    x = rng.uniform(-1.5, 1.5, size=2)
    hull = stab.support_polygon(feet)
    if len(hull) < 3:
        return
    ref = cv2.pointPolygonTest(
        hull.astype(np.float32).reshape(-1, 1, 2), tuple(map(float, x)), True
    )
    assert stab.polygon_margin(x, feet) == pytest.approx(ref, abs=1e-5)


# ------------------------------------------------------------------ centre of mass
def test_com_of_straight_legs_by_hand():
    # q = 0: every link straight out, horizontal, along the mount yaw.
    q = np.zeros(18)
    l1, l2 = ROBOT.leg.l1, ROBOT.leg.l2
    total = ROBOT.body.mass * np.asarray(ROBOT.body.com)
    for i, side in enumerate(SIDES):
        t = leg_base_transform(i)
        s = 1.0 if side == "right" else -1.0
        # frame 1 = base; frames 2, 3 = base·Rx(s pi/2) shifted by l1, l1 + l2 along x,
        # so their y axis is s·z_base and their z axis is -s·y_base
        for j, start in enumerate((0.0, l1, l1 + l2)):
            cx, cy, cz = link_inertial(j, side).com
            p_base = np.array([cx, cy, cz]) if j == 0 else np.array([start + cx, -s * cz, s * cy])
            total = total + ROBOT.links[j].mass * (t[:3, :3] @ p_base + t[:3, 3])
    expected = total / ROBOT.total_mass
    np.testing.assert_allclose(stab.center_of_mass(q), expected, atol=1e-15)


def test_com_at_stance_is_central_and_follows_the_body_pose():
    q = kin.standing_joints()
    com = stab.center_of_mass(q)
    assert abs(com[1]) < 1e-12  # mirror symmetry
    assert abs(com[0]) < 0.01
    pose = np.array([0.3, -0.2, 0.08, 0.0, 0.0, 0.5])
    cw = stab.center_of_mass(q, pose)
    t = kin.body_transform(pose)
    np.testing.assert_allclose(cw, t[:3, :3] @ com + t[:3, 3], atol=1e-15)
    # stretching the front legs forward moves the CoM forward
    feet = kin.feet_body(q)
    feet[[0, 3], 0] += 0.04
    q2 = kin.joints_from_feet_body(feet)
    assert stab.center_of_mass(q2)[0] > com[0] + 1e-3
    qb = np.stack([q, q2])
    assert stab.center_of_mass(qb).shape == (2, 3)


def test_stability_margin_of_the_stance_and_tripods():
    q = kin.standing_joints()
    bp = kin.standing_body_pose()
    all6 = stab.stability_margin(bp, q)
    assert all6 > 0.1
    for tri in TRIPODS:
        c = np.zeros(6, bool)
        c[list(tri)] = True
        m = stab.stability_margin(bp, q, c)
        assert 0.03 < m < all6
    one = np.zeros(6, bool)
    one[0] = True
    assert stab.stability_margin(bp, q, one) == -np.inf
    # the margin of the stance does not change with a yaw or a translation on flat ground
    moved = bp + np.array([1.0, 2.0, 0.0, 0.0, 0.0, 1.0])
    assert stab.stability_margin(moved, q) == pytest.approx(all6)


def test_tripod_margin_goes_negative_when_the_body_rolls_over_an_edge():
    # The margin uses the projection along gravity: rolling the body (feet fixed to it)
    # swings the CoM, which sits above the feet, over the tripod's edge.
    q = kin.standing_joints()
    c = np.zeros(6, bool)
    c[list(TRIPODS[0])] = True  # lf rm lr: one foot on the right, so rolling right tips it
    rolls = np.linspace(0.0, 1.4, 8)
    poses = np.tile(kin.standing_body_pose(), (len(rolls), 1))
    poses[:, 3] = rolls
    m = stab.stability_margin(poses, np.tile(q, (len(rolls), 1)), c)
    assert m.shape == (8,)
    assert m[0] > 0.03 and m[-1] < 0
    assert np.all(np.diff(m) < 0)


def test_swing_feet_with_failed_ik_do_not_break_the_margin():
    feet = SQUARE.copy()
    feet[5] = np.nan
    c = np.array([1, 1, 1, 1, 0, 0], bool)
    assert stab.polygon_margin((0.5, 0.5), feet, c) == pytest.approx(0.5)


# ---------------------------------------------------------------- segment distance
@pytest.mark.parametrize(
    "seg, expected",
    [
        (((0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0)), 1.0),  # parallel
        (((0, 0, 0), (1, 0, 0), (0.5, -1, 0), (0.5, 1, 0)), 0.0),  # crossing
        (((0, 0, 0), (1, 0, 0), (0.5, -1, 2), (0.5, 1, 2)), 2.0),  # skew
        (((0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)), 1.0),  # collinear, apart
        (((0, 0, 0), (1, 0, 0), (2, 1, 0), (2, 1, 0)), math.sqrt(2)),  # point
        (((0, 3, 0), (0, 3, 0), (0, 0, 0), (0, 0, 0)), 3.0),  # two points
        (((0, 0, 0), (1, 0, 0), (0.5, 0.5, 0.5), (0.5, 0.5, 0.5)), math.sqrt(0.5)),
    ],
)
def test_segment_distance_known_cases(seg, expected):
    p0, p1, q0, q1 = (np.array(v, float) for v in seg)
    assert stab.segment_distance(p0, p1, q0, q1) == pytest.approx(expected, abs=1e-12)
    assert stab.segment_distance(q1, q0, p1, p0) == pytest.approx(expected, abs=1e-12)


def test_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(9)
    s = rng.normal(size=(300, 4, 3))
    d = stab.segment_distance(s[:, 0], s[:, 1], s[:, 2], s[:, 3])
    t = np.linspace(0, 1, 401)
    for k in range(300):
        a = s[k, 0] + t[:, None] * (s[k, 1] - s[k, 0])
        b = s[k, 2] + t[:, None] * (s[k, 3] - s[k, 2])
        brute = np.min(np.linalg.norm(a[:, None] - b[None], axis=-1))
        assert d[k] <= brute + 1e-12
        step = max(np.linalg.norm(s[k, 1] - s[k, 0]), np.linalg.norm(s[k, 3] - s[k, 2])) / 400
        assert brute - d[k] < step


# ----------------------------------------------------------------- leg collisions
def test_stance_is_collision_free_and_clearance_is_batched():
    q = kin.standing_joints()
    clr = stab.adjacent_leg_clearance(q)
    assert clr.shape == (4,)
    assert np.all(clr > 0.05)
    np.testing.assert_allclose(clr[:2], clr[2:], atol=1e-12)  # mirror symmetry
    assert not stab.legs_collide(q)
    assert stab.legs_collide(q, clearance=1.0)  # a threshold above every distance
    qb = np.stack([q, q, q])
    assert stab.adjacent_leg_clearance(qb).shape == (3, 4)


def test_clearance_of_a_known_configuration():
    q = kin.standing_joints()
    pts0 = stab.leg_points(q)
    # exact clearance from the segments by hand, at the stance
    rad = np.asarray(ROBOT.link_radius)
    best = np.inf
    for ja in range(3):
        for jb in range(3):
            d = stab.segment_distance(pts0[0, ja], pts0[0, ja + 1], pts0[1, jb], pts0[1, jb + 1])
            best = min(best, d - rad[ja] - rad[jb])
    assert stab.adjacent_leg_clearance(q)[0] == pytest.approx(best)
    # now swing them into each other
    q2 = q.copy()
    q2[0 * 3] = -1.0  # lf turns counter-clockwise (toward lm)
    q2[1 * 3] = +1.0  # lm turns clockwise (toward lf)
    clr = stab.adjacent_leg_clearance(q2)
    assert clr[0] < 0 and stab.legs_collide(q2)
    assert clr[2] == pytest.approx(stab.adjacent_leg_clearance(q)[2])  # right side untouched
    # half-way toward each other: closer than at the stance, not yet touching
    q3 = q.copy()
    q3[0 * 3], q3[1 * 3] = -0.5, 0.5
    assert clr[0] < stab.adjacent_leg_clearance(q3)[0] < stab.adjacent_leg_clearance(q)[0]


def test_leg_points_are_the_fk_chain():
    q = kin.standing_joints() + 0.1
    pts = stab.leg_points(q)
    assert pts.shape == (6, 4, 3)
    feet = kin.feet_body(q)
    np.testing.assert_allclose(pts[:, 3], feet, atol=1e-15)
    for i in range(6):
        np.testing.assert_allclose(pts[i, 0], ROBOT.legs[i].position)
        assert np.linalg.norm(pts[i, 1] - pts[i, 0]) == pytest.approx(ROBOT.leg.l1)
        assert np.linalg.norm(pts[i, 2] - pts[i, 1]) == pytest.approx(ROBOT.leg.l2)
        tib = math.hypot(ROBOT.leg.l3, ROBOT.leg.d)
        assert np.linalg.norm(pts[i, 3] - pts[i, 2]) == pytest.approx(tib)


# ------------------------------------------------ fast paths = the general ones
def _frames(q18):
    # body <- MD-H frames 1..4 from the 4x4 matrices (what leg_points and the CoM
    # computed before they went closed form)
    q = np.asarray(q18).reshape(q18.shape[:-1] + (6, 3))
    return np.stack(
        [
            leg_base_transform(i) @ kin.mdh_transforms(q[..., i, :], side, True)
            for i, side in enumerate(SIDES)
        ],
        axis=-4,
    )


def test_closed_form_leg_points_and_com_match_the_matrix_chain():
    rng = np.random.default_rng(21)
    q = rng.uniform(-2.5, 2.5, (40, 18))
    t = _frames(q)
    np.testing.assert_allclose(stab.leg_points(q), t[..., :3, 3], rtol=0, atol=1e-15)
    total = ROBOT.body.mass * np.asarray(ROBOT.body.com)
    for i, side in enumerate(SIDES):
        for j in range(3):
            link = link_inertial(j, side)
            total = total + link.mass * (
                t[:, i, j, :3, :3] @ np.asarray(link.com) + t[:, i, j, :3, 3]
            )
    np.testing.assert_allclose(stab.center_of_mass(q), total / ROBOT.total_mass, rtol=0, atol=1e-15)
    assert stab.leg_points(q[0]).shape == (6, 4, 3)
    assert stab.center_of_mass(q[0]).shape == (3,)


def test_polygon_margin_paths_agree_bit_for_bit():
    # one pose with fixed contacts goes through plain floats, a few through one numpy
    # pass, many through slices: every path must give the same numbers
    rng = np.random.default_rng(22)
    feet = kin.feet_body(kin.standing_joints()) + rng.uniform(-0.04, 0.04, (300, 6, 3))
    pts = rng.uniform(-0.2, 0.2, (300, 2))
    for contact in (None, [1, 0, 1, 0, 1, 0], [1, 1, 1, 0, 1, 1], [1, 1, 0, 0, 0, 0]):
        big = stab.polygon_margin(pts, feet, contact)  # sliced batch
        few = stab.polygon_margin(pts[:7], feet[:7], contact)  # one numpy pass
        one = [stab.polygon_margin(pts[k], feet[k], contact) for k in range(7)]  # floats
        np.testing.assert_array_equal(big[:7], few)
        np.testing.assert_array_equal(few, one)
        assert np.ndim(one[0]) == 0
    varying = rng.random((300, 6)) < 0.6  # per-pose contacts
    big = stab.polygon_margin(pts, feet, varying)
    one = [stab.polygon_margin(pts[k], feet[k], varying[k]) for k in range(300)]
    np.testing.assert_array_equal(big, one)
    assert np.isinf(big).any() and (big > 0).any() and (big[np.isfinite(big)] < 0).any()


def test_leg_clearance_batches_agree_with_single_poses():
    rng = np.random.default_rng(23)
    q = kin.standing_joints() + rng.uniform(-0.4, 0.4, (400, 18))
    big = stab.adjacent_leg_clearance(q)  # more poses than one slice
    one = np.array([stab.adjacent_leg_clearance(qk) for qk in q])
    np.testing.assert_array_equal(big, one)
    assert big.shape == (400, 4)
    # and each value is the minimum over the 3x3 link pairs of segment_distance
    pts = stab.leg_points(q[:5])
    rad = np.asarray(ROBOT.link_radius)
    for p, (la, lb) in enumerate(((0, 1), (1, 2), (3, 4), (4, 5))):
        best = np.min(
            [
                stab.segment_distance(
                    pts[:, la, ja], pts[:, la, ja + 1], pts[:, lb, jb], pts[:, lb, jb + 1]
                )
                - (rad[ja] + rad[jb])
                for ja in range(3)
                for jb in range(3)
            ],
            axis=0,
        )
        np.testing.assert_array_equal(big[:5, p], best)
