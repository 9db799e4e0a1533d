"""Tests of ragno.robot.kinematics: MD-H convention, FK/IK inverses, errors, mirror symmetry."""

from __future__ import annotations

import json
import math
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ragno.robot import kinematics as kin
from ragno.robot import motion
from ragno.robot.geometry import LEG_NAMES, ROBOT, SIDES, leg_base_transform, neutral_stance

L1, L2, L3, D = 0.0323, 0.0450, 0.0700, 0.0193
SIDES2 = ("right", "left")
LIM = kin.JOINT_LIMITS
HYP = settings(max_examples=60, deadline=None)


# ------------------------------------------------------------- elementary matrices
def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def tx(a):
    t = np.eye(4)
    t[0, 3] = a
    return t


def tz(d):
    t = np.eye(4)
    t[2, 3] = d
    return t


def fk_by_table(q, side):
    """Craig's A_i = Rx Tx Rz Tz built from elementary matrices, independent of kin."""
    t = np.eye(4)
    for (alpha, a, th0, d), qi in zip(kin.mdh_table(side), [*q, 0.0], strict=True):
        t = t @ rx(alpha) @ tx(a) @ rz(th0 + qi) @ tz(d)
    return t


def quat_to_matrix(w, x, y, z):
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def paper_ik(p, eq: str, elbow: str = "up"):
    """The paper's equations exactly as printed: (1), (2a), (2b), and (3a) or (3b)."""
    x, y, z = p
    r = math.hypot(x, y)
    e = math.sqrt(r * r - D * D)
    t1 = math.atan2(y, x) + math.atan2(D, math.sqrt(r * r - D * D))
    c = math.sqrt((e - L1) ** 2 + z * z)
    c3 = (c * c - L2 * L2 - L3 * L3) / (2 * L2 * L3)
    sq = math.sqrt(max(0.0, 1 - c3 * c3))
    t3 = math.atan2(-sq if elbow == "up" else sq, c3)
    if eq == "3a":
        f, g = L3 * math.sin(-t3), L3 * math.cos(t3) + L2
        t2 = math.atan2(z, e - L1) + math.atan2(f, g)
    else:
        f, g = L3 * math.sin(t3), L3 * math.cos(-t3) + L2
        t2 = -math.atan2(z, e - L1) + math.atan2(f, g)
    return np.array([t1, t2, t3])


def rho(q):
    """Radial reach of the foot from the hip-yaw axis; the paper's eq (1) takes e >= 0,
    so IK returns the solution with the foot in front of the axis (rho > 0)."""
    q = np.asarray(q, dtype=float)
    return L1 + L2 * np.cos(q[..., 1]) + L3 * np.cos(q[..., 1] + q[..., 2])


def front_q(n, seed):
    """n joint vectors inside the limits with the foot in front of the hip-yaw axis."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(LIM[:, 0], LIM[:, 1], size=(3 * n, 3))
    return q[rho(q) > 0.002][:n]


def wrapped_diff(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


joint_q = st.tuples(st.floats(-3.0, 3.0), st.floats(-2.5, 2.5), st.floats(-3.0, 3.0)).filter(
    lambda q: 0.05 < abs(q[2]) < math.pi - 0.05
)  # away from the straight/folded knee
within_q = st.tuples(st.floats(*LIM[0]), st.floats(*LIM[1]), st.floats(*LIM[2]))
side_st = st.sampled_from(SIDES2)
elbow_st = st.sampled_from(("up", "down"))


# ---------------------------------------------------------------------- the table
def test_mdh_tables_are_table1_and_its_mirror():
    right = kin.mdh_table("right")
    np.testing.assert_allclose(
        right,
        [[0, 0, 0, 0], [math.pi / 2, L1, 0, 0], [0, L2, 0, 0], [0, L3, 0, D]],
    )
    left = kin.mdh_table("left")
    # only alpha_1 and d_4 differ, both by sign (the mirror image: z axes flipped)
    diff = np.argwhere(~np.isclose(left, right))
    assert {tuple(d) for d in diff} == {(1, 0), (3, 3)}
    assert left[1, 0] == pytest.approx(-math.pi / 2) and left[3, 3] == pytest.approx(-D)
    with pytest.raises(ValueError, match="side"):
        kin.mdh_table("middle")


@HYP
@given(joint_q, side_st)
def test_fk_is_the_product_of_the_mdh_matrices(q, side):
    ref = fk_by_table(q, side)
    np.testing.assert_allclose(kin.leg_fk(q, side), ref[:3, 3], atol=1e-15)
    cum = kin.mdh_transforms(q, side, cumulative=True)
    np.testing.assert_allclose(cum[3], ref, atol=1e-15)
    links = kin.mdh_transforms(q, side)
    np.testing.assert_allclose(links[0] @ links[1] @ links[2] @ links[3], ref, atol=1e-15)


@HYP
@given(joint_q, side_st)
def test_mujoco_style_chain_from_fixed_poses_matches_fk(q, side):
    # body i at (pos, quat) in body i-1, then a hinge about its local z by q_i
    t = np.eye(4)
    for (pos, quat), qi in zip(kin.mdh_fixed_poses(side), [*q, 0.0], strict=True):
        a = np.eye(4)
        a[:3, :3], a[:3, 3] = quat_to_matrix(*quat), pos
        t = t @ a @ rz(qi)
    np.testing.assert_allclose(t[:3, 3], kin.leg_fk(q, side), atol=1e-15)


# --------------------------------------------------------------------- FK/IK inverses
@HYP
@given(joint_q, side_st, elbow_st)
def test_fk_of_ik_round_trip_both_sides_both_elbows(q, side, elbow):
    p = kin.leg_fk(q, side)
    if rho(q) <= 1e-6:
        return  # foot behind the hip-yaw axis: not the branch eq (1) solves for
    qi = kin.leg_ik(p, side, elbow=elbow, check_limits=False)
    assert np.abs(kin.leg_fk(qi, side) - p).max() < 1e-9
    assert (qi[2] <= 0) if elbow == "up" else (qi[2] >= 0)


@HYP
@given(within_q, side_st)
def test_ik_of_fk_recovers_the_joints_within_limits(q, side):
    q = np.asarray(q)
    p = kin.leg_fk(q, side)
    qi = kin.leg_ik(p, side)  # never refused: q itself is a solution inside the limits
    assert kin.within_limits(qi) and np.abs(kin.leg_fk(qi, side) - p).max() < 1e-12
    if rho(q) >= 0.002:  # foot in front of the yaw axis: eq (1)'s branch, the same q
        assert wrapped_diff(qi, q).max() < 1e-9


@pytest.mark.parametrize("side", SIDES2)
def test_ik_solves_every_point_reachable_inside_the_limits(side):
    # joint space sampled inside the servo limits, edges and corners included: every foot
    # point gets a solution inside the limits (eq 1's branch alone refused 5.4 %)
    rng = np.random.default_rng(12)
    q = rng.uniform(LIM[:, 0], LIM[:, 1], size=(200_000, 3))
    edges = rng.integers(0, 3, size=(20_000, 3))  # each joint at its low, high or inside
    qe = np.where(edges == 0, LIM[:, 0], np.where(edges == 1, LIM[:, 1], q[:20_000]))
    q = np.concatenate([q, qe])
    p = kin.leg_fk(q, side)
    qi, ok, reason = kin.leg_ik_batch(p, side)
    assert ok.all(), f"{(~ok).sum()} refused, e.g. {p[~ok][0]} (reason {reason[~ok][0]})"
    assert kin.within_limits(qi).all()
    assert np.abs(kin.leg_fk(qi, side) - p).max() < 1e-12
    # the issue's point: q1 = -68.7 deg on eq (1)'s branch, inside the limits on the other
    qa = kin.leg_ik(
        np.array([-0.0136, -0.0182, -0.0315]) * [1, 1, 1 if side == "right" else -1], side
    )
    assert kin.within_limits(qa)


def test_ik_prefers_eq_1s_branch_and_reports_its_reason_when_neither_solves():
    q = kin.standing_joints()[9:12]  # rf: the foot well in front of its yaw axis
    p = kin.leg_fk(q, "right")
    assert wrapped_diff(kin.leg_ik(p, "right"), q).max() < 1e-12
    # behind the yaw axis, far enough that no branch is inside the limits
    with pytest.raises(kin.UnreachableError, match="outside the joint limits"):
        kin.leg_ik((-0.06, -D, -0.04), "right")


def test_right_leg_ik_is_the_papers_eq_3a_verbatim():
    q = front_q(200, 1)
    p = kin.leg_fk(q, "right")
    for elbow in ("up", "down"):
        ours = kin.leg_ik(p, "right", elbow=elbow, check_limits=False)
        lit = np.array([paper_ik(pi, "3a", elbow) for pi in p])
        assert wrapped_diff(ours, lit).max() < 1e-12


def test_printed_eq_3b_does_not_invert_the_mirrored_left_leg():
    # Documents the misprint (docs/kinematics.md): the printed (3b) has f = l3 sin(+q3),
    # which reverses the knee; with the mirror table our left-leg (3) is exact instead.
    q = front_q(200, 2)
    p = kin.leg_fk(q, "left")
    lit = np.array([paper_ik(pi, "3b") for pi in p])
    assert np.abs(kin.leg_fk(lit, "left") - p).max() > 1e-3
    ours = kin.leg_ik(p, "left", check_limits=False)
    assert np.abs(kin.leg_fk(ours, "left") - p).max() < 1e-12


@pytest.mark.parametrize("side", SIDES2)
def test_elbow_up_puts_the_knee_above_the_chord_on_both_sides(side):
    rng = np.random.default_rng(3)
    q = rng.uniform(LIM[:, 0], LIM[:, 1], size=(300, 3))
    i = LEG_NAMES.index("rm" if side == "right" else "lm")
    base = leg_base_transform(i)
    cum = base @ kin.mdh_transforms(q, side, cumulative=True)  # body <- frame k
    hip, knee, foot = cum[:, 1, :3, 3], cum[:, 2, :3, 3], cum[:, 3, :3, 3]
    u = cum[:, 0, :3, 0]  # frame 1 x axis: horizontal, radial
    zb = np.array([0.0, 0.0, 1.0])
    s_f, h_f = ((foot - hip) * u).sum(-1), (foot - hip) @ zb
    s_k, h_k = ((knee - hip) * u).sum(-1), (knee - hip) @ zb
    cross = s_f * h_k - h_f * s_k  # > 0: knee above the hip->foot chord (body z up)
    assert np.all(cross > 0)


# ------------------------------------------------------------------- unreachable
@pytest.mark.parametrize("side", SIDES2)
def test_unreachable_points_raise_with_the_reason(side):
    far = (0.30, 0.0, 0.0)
    with pytest.raises(kin.UnreachableError, match=r"beyond reach") as ei:
        kin.leg_ik(far, side)
    assert ei.value.reason == "beyond_reach"
    assert "(0.3000, 0.0000, 0.0000)" in str(ei.value) and side in str(ei.value)
    assert isinstance(ei.value, ValueError)

    with pytest.raises(kin.UnreachableError, match=r"r < d dead zone") as ei:
        kin.leg_ik((0.005, 0.01, -0.05), side)
    assert ei.value.reason == "dead_zone"

    # the foot on the hip-pitch axis: c = 0 < l3 - l2
    with pytest.raises(kin.UnreachableError, match="too close") as ei:
        kin.leg_ik((L1, -D, 0.0), side)
    assert ei.value.reason == "too_close"

    # reachable geometrically, but q1 = 2 rad is outside the +-67.5 deg coxa range
    p = kin.leg_fk((2.0, 0.1, -1.5), side)
    with pytest.raises(kin.UnreachableError, match=r"outside the joint limits \(q1=") as ei:
        kin.leg_ik(p, side)
    assert ei.value.reason == "joint_limits"
    q = kin.leg_ik(p, side, check_limits=False)  # the geometry itself is fine
    assert q[0] == pytest.approx(2.0)


def test_batch_ik_flags_instead_of_raising_and_names_the_index():
    pts = np.array([[0.07, -D, -0.065], [0.3, 0, 0], [0.005, 0.0, 0.0], [0.07, -D, -0.04]])
    q, ok = kin.leg_ik(pts, "right", raise_on_error=False)
    assert q.shape == (4, 3) and ok.tolist() == [True, False, False, True]
    assert np.isnan(q[1]).all() and np.isfinite(q[0]).all()
    q2, ok2, reason = kin.leg_ik_batch(pts, "right")
    assert reason.tolist() == [0, 2, 1, 0]
    with pytest.raises(kin.UnreachableError, match=r"index \(1,\)"):
        kin.leg_ik(pts, "right")


# ----------------------------------------------------------------- shapes, batching
@pytest.mark.parametrize("shape", [(), (7,), (2, 3, 4)])
@pytest.mark.parametrize("side", SIDES2)
def test_batch_shapes(shape, side):
    rng = np.random.default_rng(4)
    q = rng.uniform(LIM[:, 0] * 0.5, LIM[:, 1] * 0.5 + 0.3, size=shape + (3,))
    q[..., 2] = rng.uniform(-2.0, -0.8, size=shape)
    p = kin.leg_fk(q, side)
    assert p.shape == shape + (3,)
    assert kin.mdh_transforms(q, side).shape == shape + (4, 4, 4)
    qi = kin.leg_ik(p, side)
    assert qi.shape == shape + (3,)
    for idx in np.ndindex(*shape):
        np.testing.assert_allclose(kin.leg_fk(q[idx], side), p[idx], atol=1e-15)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        kin.leg_fk(np.zeros(shape + (4,)), side)


def test_single_pose_and_list_input():
    q = kin.leg_ik([0.07, -D, 0.065], "left")  # left base z points down: +z is below
    assert q.shape == (3,) and isinstance(q, np.ndarray)


# -------------------------------------------------------------------------- mirror
@HYP
@given(within_q, st.sampled_from([("lf", "rf"), ("lm", "rm"), ("lr", "rr")]))
def test_left_and_right_legs_are_mirror_images(q, pair):
    li, ri = LEG_NAMES.index(pair[0]), LEG_NAMES.index(pair[1])
    tl, tr = leg_base_transform(li), leg_base_transform(ri)
    right_foot = tr[:3, :3] @ kin.leg_fk(q, "right") + tr[:3, 3]
    left_foot = tl[:3, :3] @ kin.leg_fk(q, "left") + tl[:3, 3]
    mirror = np.array([1.0, -1.0, 1.0])
    np.testing.assert_allclose(left_foot, right_foot * mirror, atol=1e-15)
    # and back: IK of the mirrored point on the left gives the right leg's joints
    p_left = tl[:3, :3].T @ (right_foot * mirror - tl[:3, 3])
    qr, okr = kin.leg_ik(tr[:3, :3].T @ (right_foot - tr[:3, 3]), "right", raise_on_error=False)
    ql, okl = kin.leg_ik(p_left, "left", raise_on_error=False)
    assert okr == okl
    if okr:
        assert wrapped_diff(ql, qr).max() < 1e-9


# ---------------------------------------------------------------- limits and pulses
def test_servo_pulse_mapping():
    assert kin.DEG_PER_US == pytest.approx(0.1125)  # HS-645MG: 45 deg per 400 us
    for j in range(3):
        assert kin.angle_to_pulse_us(kin.NEUTRAL_ANGLE[j], j) == pytest.approx(1500.0)
        assert kin.angle_to_pulse_us(LIM[j, 0], j) == pytest.approx(900.0)
        assert kin.angle_to_pulse_us(LIM[j, 1], j) == pytest.approx(2100.0)
        assert kin.pulse_us_to_angle(900.0, j) == pytest.approx(LIM[j, 0])
    assert np.degrees(LIM[:, 1] - LIM[:, 0]) == pytest.approx([135.0] * 3)
    us = np.random.default_rng(5).uniform(900, 2100, size=(4, 18))
    q = kin.pulses_us_to_angles(us)
    assert q.shape == (4, 18)
    np.testing.assert_allclose(kin.angles_to_pulses_us(q), us, atol=1e-9)
    assert kin.within_limits(q).all()
    # broadcasting a joint-index array
    np.testing.assert_allclose(kin.angle_to_pulse_us(kin.NEUTRAL_ANGLE, np.arange(3)), 1500.0)
    assert kin.JOINT_LIMITS_18.shape == (18, 2)


def test_standing_pose_is_well_inside_the_limits():
    q = kin.standing_joints()
    assert q.shape == (18,)
    margin = np.minimum(q - kin.JOINT_LIMITS_18[:, 0], kin.JOINT_LIMITS_18[:, 1] - q)
    assert margin.min() > math.radians(30)
    np.testing.assert_allclose(kin.feet_body(q), neutral_stance(), atol=1e-12)
    us = kin.angles_to_pulses_us(q)
    assert np.all((us > 1300) & (us < 1700))


# ------------------------------------------------------------ whole robot (eq 4)
def test_rpy_matrix_is_zyx_and_inverts():
    r = kin.rpy_matrix([0.1, -0.2, 0.3])
    ref = (
        rz(0.3)[:3, :3]
        @ np.array(
            [[math.cos(-0.2), 0, math.sin(-0.2)], [0, 1, 0], [-math.sin(-0.2), 0, math.cos(-0.2)]]
        )
        @ rx(0.1)[:3, :3]
    )
    np.testing.assert_allclose(r, ref, atol=1e-15)
    rpy = np.random.default_rng(6).uniform(-1.2, 1.2, size=(50, 3))
    np.testing.assert_allclose(kin.matrix_rpy(kin.rpy_matrix(rpy)), rpy, atol=1e-12)


body_pose_st = st.tuples(
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(0.03, 0.12),
    st.floats(-0.3, 0.3),
    st.floats(-0.3, 0.3),
    st.floats(-math.pi, math.pi),
)


@HYP
@given(body_pose_st, st.integers(0, 2**32 - 1))
def test_robot_fk_ik_round_trip_random_body_poses(pose, seed):
    rng = np.random.default_rng(seed)
    q = kin.standing_joints() + rng.uniform(-0.25, 0.25, size=18)
    feet = kin.robot_fk(pose, q)
    assert feet.shape == (6, 3)
    # eq 4 by hand for one leg: O_R · O_i · A1..A4
    i = int(rng.integers(6))
    s = (
        kin.body_transform(pose)
        @ leg_base_transform(i)
        @ fk_by_table(q[3 * i : 3 * i + 3], SIDES[i])
    )
    np.testing.assert_allclose(feet[i], s[:3, 3], atol=1e-12)
    qi = kin.robot_ik(pose, feet)
    assert wrapped_diff(qi, q).max() < 1e-9
    assert np.abs(kin.robot_fk(pose, qi) - feet).max() < 1e-9


def test_robot_fk_ik_batched():
    rng = np.random.default_rng(7)
    poses = np.column_stack(
        [rng.uniform(-1, 1, (5, 2)), rng.uniform(0.05, 0.1, 5), rng.uniform(-0.2, 0.2, (5, 3))]
    )
    q = kin.standing_joints() + rng.uniform(-0.2, 0.2, size=(5, 18))
    feet = kin.robot_fk(poses, q)
    assert feet.shape == (5, 6, 3)
    for k in range(5):
        np.testing.assert_allclose(feet[k], kin.robot_fk(poses[k], q[k]), atol=1e-15)
    qi, ok = kin.robot_ik(poses, feet, raise_on_error=False)
    assert qi.shape == (5, 18) and ok.shape == (5, 6) and ok.all()
    assert wrapped_diff(qi, q).max() < 1e-9


def test_robot_ik_names_the_failing_leg():
    pose = kin.standing_body_pose()
    feet = kin.robot_fk(pose, kin.standing_joints())
    feet[4, 1] -= 0.2  # rm foot far out to the right
    with pytest.raises(kin.UnreachableError, match=r"leg rm \(right\).*beyond reach") as ei:
        kin.robot_ik(pose, feet)
    assert ei.value.leg == "rm"
    q, ok = kin.robot_ik(pose, feet, raise_on_error=False)
    assert ok.tolist() == [True, True, True, True, False, True]


def test_standing_pose_has_stride_room():
    st0 = neutral_stance()
    for dv in [
        (0.05, 0, 0),
        (-0.05, 0, 0),
        (0, 0.04, 0),
        (0, -0.04, 0),
        (0.05, 0, 0.03),
        (-0.05, 0, 0.03),
        (0.035, 0.035, 0),
    ]:
        _, ok = kin.joints_from_feet_body(st0 + np.array(dv), raise_on_error=False)
        assert ok.all(), dv


# ----------------------------------------------------------- body motion from feet
def _motion(dx, dy, dz, roll, pitch, yaw):
    return kin.body_transform([dx, dy, dz, roll, pitch, yaw])


@pytest.mark.parametrize("planar", [False, True])
def test_body_motion_from_feet_recovers_a_known_motion(planar):
    rng = np.random.default_rng(8)
    b0 = kin.body_transform([0.3, -0.2, 0.07, 0.02, -0.01, 0.4])
    delta = _motion(
        0.03,
        -0.02,
        0.0 if planar else 0.005,
        0.0 if planar else 0.03,
        0.0 if planar else -0.02,
        0.15,
    )
    b1 = b0 @ delta
    pose0 = np.r_[b0[:3, 3], kin.matrix_rpy(b0[:3, :3])]
    world = kin.robot_fk(pose0, kin.standing_joints())  # stance feet: fixed in the world

    def in_body(b):
        return (world - b[:3, 3]) @ b[:3, :3]

    p0, p1 = in_body(b0), in_body(b1)
    # swing legs (not in contact) move arbitrarily and must be ignored
    contact = np.array([1, 0, 1, 0, 1, 1], bool)
    p1[~contact] += rng.normal(0, 0.05, size=(2, 3))
    est = motion.body_motion_from_feet(p0, p1, contact=contact, planar=planar)
    np.testing.assert_allclose(est, delta, atol=1e-12)
    if planar:
        np.testing.assert_allclose(motion.transform_to_xyyaw(est), [0.03, -0.02, 0.15], atol=1e-12)


def test_tip_moving_right_moves_the_body_left_batched():
    p0 = np.repeat(neutral_stance()[None], 3, 0)
    shift = np.array([[0, -0.01, 0], [0, -0.02, 0], [0.01, 0, 0]])  # feet right, right, fwd
    est = motion.body_motion_from_feet(p0, p0 + shift[:, None, :])
    assert est.shape == (3, 4, 4)
    np.testing.assert_allclose(est[:, :3, 3], -shift, atol=1e-12)  # body left, left, back
    np.testing.assert_allclose(est[:, :3, :3], np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-12)


def test_rigid_fit_needs_a_point():
    with pytest.raises(ValueError, match="at least one"):
        motion.rigid_fit(np.zeros((3, 3)), np.zeros((3, 3)), weights=np.zeros(3))


# --------------------------------------------------------------- CLI and the bench
def test_kin_cli_fk_ik_and_errors(capsys):
    from ragno.cli import main

    assert main(["kin", "fk", "--leg", "rm", "--json", "0", "0.2", "-1.6"]) == 0
    out = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(out["foot_base"], kin.leg_fk([0, 0.2, -1.6], "right"))
    assert out["leg"] == "rm" and len(out["foot_body"]) == 3
    p = neutral_stance()[0]
    assert main(["kin", "ik", "--leg", "lf", "--frame", "body", "--json", *map(str, p)]) == 0
    out = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(out["q"], kin.standing_joints()[:3], atol=1e-4)
    assert main(["kin", "ik", "--side", "right", "0.3", "0", "0"]) == 1
    assert "beyond reach" in capsys.readouterr().err
    assert main(["kin", "fk", "--leg", "xx", "0", "0", "0"]) == 1
    assert "unknown leg" in capsys.readouterr().err


def test_kin_sweep_writes_png_and_summary(tmp_path, capsys):
    import time

    from ragno.cli import main

    t0 = time.process_time()  # CPU time: wall time varies with the machine's load
    assert main(["kin", "sweep", "--out", str(tmp_path), "--res", "81", "--json"]) == 0
    assert time.process_time() - t0 < 10
    s = json.loads(capsys.readouterr().out)
    png = Path(s["png"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "summary.json").is_file()
    assert s["stride_reach_m"]["min_any_direction"] >= 0.05
    assert s["stance_margin_m"]["tripod A (lf rm lr)"] > 0.03
    assert s["min_adjacent_clearance_tripod_0.05_m"] > 0


def test_bench_ik_runs_and_agrees(capsys, monkeypatch):
    path = Path(__file__).resolve().parent.parent / "bench" / "bench_ik.py"
    monkeypatch.setattr(sys, "argv", [str(path), "-n", "3000", "--repeat", "1", "--json"])
    with pytest.raises(SystemExit) as ei:
        runpy.run_path(str(path), run_name="__main__")
    assert ei.value.code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["results_agree"] and out["n"] == 3000 and out["batch_solves_per_s"] > 0
    assert ROBOT.leg.l1 == L1  # the bench and the tests use the one geometry


# ------------------------------------------------ batched paths = the per-leg ones
def test_whole_robot_ik_and_fk_are_bit_for_bit_the_per_leg_functions():
    # joints_from_feet_body / feet_body solve all six legs in one pass; the numbers must
    # be exactly what leg_ik_batch / leg_fk give leg by leg (and any batch shape)
    rng = np.random.default_rng(11)
    bases = [leg_base_transform(i) for i in range(6)]
    for shape in [(), (1,), (7,), (3, 5)]:
        feet = neutral_stance() + rng.uniform(-0.07, 0.07, shape + (6, 3))
        q18, ok = kin.joints_from_feet_body(feet, raise_on_error=False)
        qs = np.asarray(rng.uniform(-1.5, 0.5, shape + (18,)))
        fb = kin.feet_body(qs)
        for i, side in enumerate(SIDES):
            r, t = bases[i][:3, :3], bases[i][:3, 3]
            d = feet[..., i, :] - t  # to the leg base as plain sums (no fused multiply-adds)
            p = (d[..., 0, None] * r[0] + d[..., 1, None] * r[1]) + d[..., 2, None] * r[2]
            qi, oki, _ = kin.leg_ik_batch(p, side)
            np.testing.assert_array_equal(q18[..., 3 * i : 3 * i + 3], qi)
            np.testing.assert_array_equal(ok[..., i], oki)
            fi = kin.leg_fk(qs[..., 3 * i : 3 * i + 3], side) @ r.T + t
            np.testing.assert_array_equal(fb[..., i, :], fi)
        assert ok.shape == shape + (6,) and q18.shape == shape + (18,)
    assert 0 < ok.mean() < 1  # both branches exercised


def test_mdh_transforms_are_the_link_matrices_multiplied_in_order():
    rng = np.random.default_rng(12)
    q = rng.uniform(-2, 2, (5, 3))
    for side in SIDES2:
        table = kin.mdh_table(side)
        mats = [
            kin._mdh_matrix(al, a, th0 + th, d)
            for (al, a, th0, d), th in zip(
                table, [q[:, 0], q[:, 1], q[:, 2], np.zeros(5)], strict=True
            )
        ]
        np.testing.assert_array_equal(kin.mdh_transforms(q, side), np.stack(mats, axis=-3))
        for k in range(1, 4):
            mats[k] = mats[k - 1] @ mats[k]
        np.testing.assert_array_equal(
            kin.mdh_transforms(q, side, cumulative=True), np.stack(mats, axis=-3)
        )
    assert not kin._MDH_SIDE["left"].template.flags.writeable  # computed once, shared


def test_the_odometry_planar_fit_is_the_general_one_to_the_bit():
    """`planar_motion_from_feet` (the leg odometry's every tick) gives the bits of the general
    planar fit and its (dx, dy, dyaw), on stance sets of 1 to 6 feet at every scale, moved,
    turned, still, collinear, coincident; a NaN refused by both."""
    rng = np.random.default_rng(15)
    cases = 0
    for trial in range(6000):
        k = 1 + trial % 6
        scale = float(rng.choice([1e-6, 1e-3, 0.1, 1.0, 30.0]))
        a = rng.normal(size=(k, 3)) * scale
        yaw = rng.normal() * 0.1
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        b = a @ rot.T + rng.normal(size=3) * 0.01 * scale + rng.normal(size=(k, 3)) * 1e-4 * scale
        if trial % 7 == 0:
            b = a.copy()
        if trial % 11 == 0:
            a[:, 1] = b[:, 1] = 0.0
        if trial % 13 == 0:
            a[:] = a[0]
        if trial == 17:  # both refuse it alike
            b[0, 0] = np.nan
            with pytest.raises(np.linalg.LinAlgError):
                motion.body_motion_from_feet(a, b, planar=True)
            with pytest.raises(np.linalg.LinAlgError):
                motion.planar_motion_from_feet(a, b)
            cases += 1
            continue
        ref = motion.transform_to_xyyaw(motion.body_motion_from_feet(a, b, planar=True))
        got = np.array(motion.planar_motion_from_feet(a, b))
        assert got.tobytes() == ref.tobytes(), (trial, got, ref)
        cases += 1
    assert cases == 6000
