"""Visual odometry and its fusion: the ground geometry, the sim's rendered camera moved by known
steps, the floor plane from the stance feet, and the fusion's bias estimates."""

from __future__ import annotations

import math

import cv2
import mujoco
import numpy as np
import pytest

from ragno.nav.fusion import PoseFusion, between, compose
from ragno.nav.vo import (
    Ground,
    GroundCamera,
    GroundVO,
    Increment,
    ground_from_feet,
    ground_of_points,
)
from ragno.robot import kinematics
from ragno.robot.geometry import ROBOT
from ragno.scenario import parse_scenario
from ragno.twin.engine import SimEngine


def test_the_optical_axis_meets_the_floor_where_the_mount_says():
    cam = GroundCamera.front(160, 120)
    centre = np.array([[cam.width / 2 - 0.5, cam.height / 2 - 0.5]])
    h = ROBOT.body_height
    pts, ok = cam.ground_points(centre, h)
    z = h + cam.position[2]
    assert ok[0]
    assert pts[0, 0] == pytest.approx(cam.position[0] + z / math.tan(cam.rpy[1]), rel=1e-9)
    assert pts[0, 1] == pytest.approx(0.0, abs=1e-12)
    # The top row looks above the horizon: no floor there.
    _, ok = cam.ground_points(np.array([[80.0, 0.0]]), h)
    assert not ok[0]


def test_the_floor_plane_from_the_feet_of_a_tilted_body():
    q = kinematics.standing_joints()
    flat = ground_from_feet(q, np.ones(6, bool))
    assert flat is not None
    assert flat.roll == pytest.approx(0.0, abs=1e-6)
    assert flat.pitch == pytest.approx(0.0, abs=1e-6)
    assert flat.height == pytest.approx(ROBOT.body_height, abs=1e-6)
    # The same feet seen from a body pitched 3 deg nose down (feet rotated the other way).
    r = kinematics.rpy_matrix(np.array([0.0, math.radians(3.0), 0.0]))
    feet = kinematics.feet_body(q) @ r  # body <- level: level points rotated by R^T
    tilted = ground_of_points(feet[[0, 2, 4]])
    assert math.degrees(tilted.pitch) == pytest.approx(3.0, abs=1e-6)
    assert tilted.roll == pytest.approx(0.0, abs=1e-9)
    assert ground_from_feet(q, np.array([1, 1, 0, 0, 0, 0], bool)) is None


class _Renderer:
    """The sim's front camera at a body pose set directly (the standing robot, moved)."""

    def __init__(self, width: int, height: int):
        self.e = SimEngine(parse_scenario("name: vo\nduration: 10\n"))
        self.r = mujoco.Renderer(self.e.m, height=height, width=width)
        self.d = mujoco.MjData(self.e.m)
        self.d.qpos[:] = self.e.d.qpos
        self.height = float(self.d.qpos[2])

    def gray(self, x: float, y: float, yaw: float, pitch: float = 0.0) -> np.ndarray:
        self.d.qpos[0], self.d.qpos[1] = x, y
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, kinematics.rpy_matrix(np.array([0.0, pitch, yaw])).ravel())
        self.d.qpos[3:7] = quat
        mujoco.mj_kinematics(self.e.m, self.d)
        mujoco.mj_camlight(self.e.m, self.d)
        self.r.update_scene(self.d, camera="front")
        ok, jpg = cv2.imencode(".jpg", self.r.render()[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 80])
        return cv2.imdecode(jpg, cv2.IMREAD_GRAYSCALE)

    def close(self) -> None:
        self.r.close()


@pytest.mark.parametrize("size", [(160, 120), (320, 240)])
def test_vo_measures_known_steps_on_the_rendered_floor(size):
    """Random steps (0-20 mm forward, +-5 mm sideways, +-1.7 deg) of the rendered robot:
    every step is measured, within 1.5 mm and 0.15 deg (sd), with no bias beyond 0.5 mm and
    the distance within 2 % (the guess it is given is 5 % short)."""
    ren = _Renderer(*size)
    try:
        vo = GroundVO(GroundCamera.front(*size))
        rng = np.random.default_rng(3)
        pose = np.array([0.03, 0.01, 0.1])
        ground = Ground(ren.height)
        assert vo.step(ren.gray(*pose), ground) is None  # the first frame
        errors, forward = [], []
        for _ in range(30):
            step = np.array(
                [rng.uniform(0, 0.02), rng.uniform(-0.005, 0.005), rng.uniform(-0.03, 0.03)]
            )
            pose = compose(pose, step)
            # the legs' guess, 5 % short as the feet slip: it only tells where to look
            inc = vo.step(ren.gray(*pose), ground, 0.95 * step)
            assert inc is not None, "a step on a textured floor was not measured"
            errors.append((inc.dx - step[0], inc.dy - step[1], inc.dyaw - step[2]))
            forward.append((inc.dx, step[0]))
    finally:
        ren.close()
    e = np.array(errors)
    f = np.array(forward).sum(axis=0)
    assert abs(f[0] / f[1] - 1) < 0.02, f"steps measured {100 * (f[0] / f[1] - 1):+.1f} %"
    assert np.all(np.abs(e[:, :2].mean(axis=0)) < 0.0005), e.mean(axis=0)
    assert np.all(e[:, :2].std(axis=0) < 0.0015), e.std(axis=0)
    assert math.degrees(e[:, 2].std()) < 0.15


def _walk_pitching(ren: _Renderer, frames: int, seed: int, pitch_sd_deg: float):
    """Walking steps (15 mm forward, a little sideways and turning) of the rendered robot
    whose body pitches at random from frame to frame (sd in degrees): poses, pitches, images."""
    rng = np.random.default_rng(seed)
    pose, poses, pitches = np.array([0.03, 0.01, 0.1]), [], []
    for _ in range(frames + 1):
        poses.append(pose)
        pitches.append(math.radians(rng.normal(0.0, pitch_sd_deg)))
        pose = compose(pose, [0.015, rng.uniform(-0.002, 0.002), rng.uniform(-0.01, 0.01)])
    images = [ren.gray(*p, pitch=q) for p, q in zip(poses, pitches, strict=True)]
    return poses, pitches, images


def _distance_ratio(vo: GroundVO, poses, grounds, images) -> tuple[float, int]:
    """Measured forward distance over the true one, and the frames not measured."""
    vo.step(images[0], grounds[0])
    measured = true = 0.0
    refused = 0
    for k in range(1, len(images)):
        step = between(poses[k - 1], poses[k])
        inc = vo.step(images[k], grounds[k], step)
        if inc is None:
            refused += 1
            continue
        measured, true = measured + inc.dx, true + step[0]
    return measured / true, refused


def test_vo_is_not_shortened_by_the_body_pitching_between_frames():
    """The body pitches by 0.1 deg (sd) from frame to frame, each frame's floor known exactly:
    the warp then resamples the previous frame at a sub-pixel phase that changes every frame;
    tracked on the sharp images the steps came out 2.1-3.3 % short (walks seeded 3-8). Two
    walks here, within 2 % together."""
    ren = _Renderer(160, 120)
    ratios = []
    try:
        for seed in (3, 4):
            poses, pitches, images = _walk_pitching(ren, 40, seed=seed, pitch_sd_deg=0.1)
            grounds = [Ground(ren.height, 0.0, p) for p in pitches]
            vo = GroundVO(GroundCamera.front(160, 120))
            ratio, refused = _distance_ratio(vo, poses, grounds, images)
            assert refused == 0
            ratios.append(ratio)
    finally:
        ren.close()
    ratio = float(np.mean(ratios))
    assert abs(ratio - 1) < 0.02, f"steps measured {100 * (ratio - 1):+.1f} %"


def test_vo_measures_every_frame_whose_floor_tilt_is_a_little_off():
    """The floor's tilt from the stance feet is a few hundredths of a degree off (the pots):
    here 0.06 deg (sd) on a level walk. A far point moves ~6 mm per 0.1 deg, so a frame pair
    whose tilt errors differ disagreed at the far tracks and was refused (9 of 40 frames on
    this walk; the frames refused are not a fair sample, the distance of those kept was 1-6 %
    off on walks seeded 3-8). Now every frame is measured, each frame's tilt error entering
    one step long and the next short."""
    ren = _Renderer(160, 120)
    try:
        poses, _, images = _walk_pitching(ren, 40, seed=3, pitch_sd_deg=0.0)
    finally:
        ren.close()
    rng = np.random.default_rng(4)
    grounds = [Ground(ren.height, 0.0, math.radians(rng.normal(0.0, 0.06))) for _ in images]
    ratio, refused = _distance_ratio(GroundVO(GroundCamera.front(160, 120)), poses, grounds, images)
    assert refused == 0
    assert abs(ratio - 1) < 0.03, f"steps measured {100 * (ratio - 1):+.1f} %"


def test_vo_refuses_a_frame_without_floor():
    vo = GroundVO(GroundCamera.front(160, 120))
    blank = np.full((120, 160), 128, np.uint8)
    vo.step(blank, Ground(ROBOT.body_height))
    assert vo.step(blank, Ground(ROBOT.body_height)) is None
    assert vo.rejected == 1


def test_fusion_learns_the_legs_scale_and_the_gyro_bias():
    """Legs 5 % short and a gyro 0.01 rad/s biased, a camera unbiased but noisy: the fused
    track ends within 1 % of the truth's distance where the legs' ends 5 % off."""
    rng = np.random.default_rng(0)
    dt, truth, legs_pose = 0.1, np.zeros(3), np.zeros(3)
    fusion = PoseFusion(learn_bias=True)
    for k in range(600):
        step = np.array([0.012, 0.0, 0.03 if (k // 100) % 2 else 0.0])
        truth = compose(truth, step)
        legs = np.array([0.95 * step[0], 0.0, step[2] + 0.01 * dt])
        legs_pose = compose(legs_pose, legs)
        vo = Increment(
            step[0] + rng.normal(0, 0.002),
            rng.normal(0, 0.002),
            step[2] + rng.normal(0, 0.002),
            0.002,
            0.002,
            40,
            50,
        )
        fusion.step(dt, legs, vo if k % 3 else None)  # a third of the frames unmeasured
    walked = 600 * 0.012
    fused_err = np.hypot(*between(truth, fusion.pose)[:2])
    legs_err = np.hypot(*between(truth, legs_pose)[:2])
    assert legs_err > 0.03 * walked
    assert fused_err < 0.01 * walked, (fused_err, legs_err)
    assert fusion.scale.value == pytest.approx(1 / 0.95, rel=0.03)
    assert fusion.bias.value == pytest.approx(0.01, abs=0.003)


def _state(t: float, x: float):
    """The robot's messages of one tick: standing feet, all switches closed, odometry at x."""
    from ragno.msgs import BodyPose, FootContacts, GaitPhase, JointState, LegPhase

    msgs = [
        JointState(position=list(kinematics.standing_joints())),
        FootContacts(contact=[True] * 6),
        GaitPhase(legs=[LegPhase(swing=False) for _ in range(6)]),
        BodyPose(x=x, z=ROBOT.body_height, source="odometry"),
    ]
    for m in msgs:
        m.header.stamp.FromNanoseconds(int(round(t * 1e9)))
    return msgs


def _feed(order: str):
    """Ten frames and their ticks' state to a PoseTracker; `order`: frames before their
    odometry ("frames_first") or after it; returns the poses (t, x)."""
    from ragno.services.vision.pose import PoseTracker

    tr, out = PoseTracker(), []
    gray = np.full((120, 160), 128, np.uint8)  # no floor texture: legs + gyro only
    for k in range(1, 11):
        t = 0.1 * k
        joints, contacts, phase, odom = _state(t, 0.01 * k)
        if order == "frames_first":
            out += tr.frame(gray, t)
        tr.on_joints(joints)
        tr.on_contacts(contacts)
        tr.on_phase(phase)
        out += tr.on_odometry(odom)
        if order != "frames_first":
            out += tr.frame(gray, t)
    return [(round(p.header.stamp.ToNanoseconds() * 1e-9, 3), round(p.x, 9)) for p in out]


def test_the_fused_pose_depends_on_the_stamps_not_the_arrival_order():
    first, after = _feed("frames_first"), _feed("odometry_first")
    assert first == after
    assert len(first) == 10
    assert first[-1] == (1.0, pytest.approx(0.1))  # the legs' 10 cm, no camera fit


def test_a_camera_with_a_biased_yaw_does_not_turn_the_fused_heading():
    """The camera's yaw biased as measured on the checkered floor (-0.01 deg a frame), the
    gyro right: the fused heading follows the gyro (within 0.5 deg over 600 frames), where
    learning the gyro's bias from the camera turns it by degrees."""
    rng = np.random.default_rng(1)

    def walk(fusion):
        truth = np.zeros(3)
        for k in range(600):
            step = np.array([0.012, 0.0, 0.03 if (k // 100) % 2 else 0.0])
            truth = compose(truth, step)
            legs = np.array([0.97 * step[0], 0.0, step[2] + rng.normal(0, 0.0003)])
            vo = Increment(
                step[0] + rng.normal(0, 0.0025),
                rng.normal(0, 0.0025),
                step[2] - math.radians(0.01) + rng.normal(0, 0.0016),
                0.0025,
                0.0016,
                40,
                50,
            )
            fusion.step(0.1, legs, vo)
        return math.degrees(abs(between(truth, fusion.pose)[2]))

    assert walk(PoseFusion()) < 0.5
    assert walk(PoseFusion(learn_bias=True)) > 2.0


def test_a_step_depends_on_its_two_frames_alone():
    """The same two frames give the same step, whatever frames came before (a lockstep run
    repeats even if one run dropped a frame the other did not)."""
    ren = _Renderer(160, 120)
    try:
        poses = [(0.03, 0.01, 0.1), (0.045, 0.012, 0.11), (0.06, 0.01, 0.125)]
        frames = [ren.gray(*p) for p in poses]
    finally:
        ren.close()
    ground = Ground(ren.height)
    guess = np.array([0.015, 0.0, 0.015])
    a = GroundVO(GroundCamera.front(160, 120))
    for f in frames[:2]:
        a.step(f, ground, guess)
    b = GroundVO(GroundCamera.front(160, 120))
    b.step(frames[1], ground)
    assert a.step(frames[2], ground, guess) == b.step(frames[2], ground, guess)


def test_the_legs_scale_is_the_ratio_of_the_sums_under_a_noisy_camera():
    """Legs 5 % short, the camera's step unbiased but scattered by ~25 % a frame (its 2-3 mm
    on a 12 mm step, as on the stack's walks): the scale comes out within 1 % of the legs'
    true scale. Cutting each frame's ratio at fixed limits cut one tail of the scatter
    more than the other, and a per-frame filter followed the last frames' noise."""
    rng = np.random.default_rng(3)
    fusion = PoseFusion()
    for k in range(600):
        step = np.array([0.012, 0.0, 0.02 if (k // 60) % 2 else -0.02])
        legs = np.array([0.95 * step[0], 0.0, step[2]])
        vo = Increment(
            step[0] + rng.normal(0, 0.003),
            rng.normal(0, 0.003),
            step[2] + rng.normal(0, 0.0016),
            0.003,
            0.0016,
            40,
            50,
        )
        fusion.step(0.1, legs, vo)
    assert fusion.scale.value == pytest.approx(1 / 0.95, rel=0.01)
