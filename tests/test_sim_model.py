"""The sim's MuJoCo model: legs agree with ragno.robot.kinematics, servos, every terrain kind."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ragno.robot import kinematics
from ragno.robot.geometry import LEG_NAMES, ROBOT
from ragno.scenario import Start, Terrain, parse_scenario
from ragno.twin.model import build_model, ground_height, place_standing
from ragno.twin.servos import HS645MG
from ragno.twin.terrain import contact_params


@pytest.fixture(scope="module")
def flat():
    sm = build_model(Terrain())
    return sm, mujoco.MjData(sm.model)


def test_feet_agree_with_leg_fk_for_random_joints(flat):
    sm, d = flat
    rng = np.random.default_rng(42)
    lim = kinematics.JOINT_LIMITS_18
    for _ in range(200):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        d.qpos[0:3] = rng.uniform(-1, 1, 3)
        quat = rng.normal(size=4)
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        d.qpos[sm.joint_qpos] = q
        mujoco.mj_kinematics(sm.model, d)
        r, p = d.xmat[sm.torso].reshape(3, 3), d.xpos[sm.torso]
        feet_body = (d.site_xpos[sm.foot_sites] - p) @ r
        assert np.abs(feet_body - kinematics.feet_body(q)).max() < 1e-3
        # Per leg, in the leg base frame, against leg_fk itself.
        for i in range(6):
            from ragno.robot.geometry import leg_base_transform

            t = leg_base_transform(i)
            in_base = t[:3, :3].T @ (feet_body[i] - t[:3, 3])
            fk = kinematics.leg_fk(q[3 * i : 3 * i + 3], ROBOT.legs[i].side)
            assert np.allclose(in_base, fk, atol=1e-9)


def test_joints_actuators_and_servo_constants(flat):
    sm, _ = flat
    m = sm.model
    assert m.nu == 18 and m.njnt == 19
    lim = kinematics.JOINT_LIMITS_18
    rng_ = m.jnt_range[1:]
    assert np.allclose(rng_[:, 0], lim[:, 0] - HS645MG.limit_margin)
    assert np.allclose(rng_[:, 1], lim[:, 1] + HS645MG.limit_margin)
    assert np.allclose(m.actuator_ctrlrange, [[-0.9, 0.9]] * 18)
    assert np.allclose(m.dof_damping[6:], 0.9 / 5.0)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(1, 19)]
    assert names[:3] == ["lf_coxa", "lf_femur", "lf_tibia"] and names[-1] == "rr_tibia"
    assert abs(sum(m.body_mass) - ROBOT.total_mass) < 1e-9
    for i, n in enumerate(LEG_NAMES):
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, sm.foot_sites[i]) == f"{n}_foot"


def _height(terrain: Terrain, x: float, y: float = 0.0) -> float:
    sm = build_model(terrain)
    d = mujoco.MjData(sm.model)
    mujoco.mj_forward(sm.model, d)
    return ground_height(sm, d, x, y)


def test_slope_heights_and_directions():
    t = math.tan(math.radians(10))
    assert _height(Terrain(kind="slope", angle_deg=10, axis="x"), 1.0) == pytest.approx(t, abs=1e-6)
    assert _height(Terrain(kind="slope", angle_deg=10, axis="-x"), 1.0) == pytest.approx(
        -t, abs=1e-6
    )
    assert _height(Terrain(kind="slope", angle_deg=10, axis="y"), 0.0, 0.5) == pytest.approx(
        0.5 * t, abs=1e-6
    )
    ramp = Terrain(kind="slope", angle_deg=10, axis="x", at=0.5)
    assert _height(ramp, 0.2) == pytest.approx(0.0, abs=1e-6)
    assert _height(ramp, 1.5) == pytest.approx(t, abs=1e-6)
    down = Terrain(kind="slope", angle_deg=-10, axis="x", at=0.5)
    assert _height(down, 0.2) == pytest.approx(0.0, abs=1e-6)
    assert _height(down, 1.5) == pytest.approx(-t, abs=1e-6)


def test_steps_holes_and_rough_heights():
    steps = Terrain(kind="steps", height=0.03, at_x=(0.4, 0.7))
    assert [round(_height(steps, x), 6) for x in (0.2, 0.5, 0.9)] == [0.0, 0.03, 0.06]
    down = Terrain(kind="steps", height=-0.02, at_x=(0.4,))
    assert [round(_height(down, x), 6) for x in (0.2, 0.5)] == [0.0, -0.02]
    holes = Terrain(kind="holes", size=0.06, at_x=(0.35, 0.75), at_y=(0.14, -0.14), depth=0.08)
    assert _height(holes, 0.35, 0.14) == pytest.approx(-0.08, abs=1e-6)
    assert _height(holes, 0.75, -0.14) == pytest.approx(-0.08, abs=1e-6)
    assert _height(holes, 0.35, 0.0) == pytest.approx(0.0, abs=1e-6)
    assert _height(holes, 0.35, 0.175) == pytest.approx(0.0, abs=1e-6)
    rough = Terrain(kind="rough", amplitude=0.03, seed=7, extent=4.0, clear_radius=0.25)
    sm = build_model(rough)
    d = mujoco.MjData(sm.model)
    mujoco.mj_forward(sm.model, d)
    hs = [
        ground_height(sm, d, x, y) for x, y in np.random.default_rng(1).uniform(-1.5, 1.5, (200, 2))
    ]
    assert -0.015 - 1e-6 <= min(hs) and max(hs) <= 0.015 + 1e-6 and np.ptp(hs) > 0.015
    centre = [ground_height(sm, d, x, y) for x, y in ((0, 0), (0.1, 0.05), (-0.12, -0.1))]
    assert np.allclose(centre, 0.0, atol=1e-4)  # flattened around the start
    again = build_model(rough)
    assert np.array_equal(again.model.hfield_data, sm.model.hfield_data)  # seeded


def test_softness_maps_to_solref_and_sinks_the_feet():
    (tc0, _), imp0 = contact_params(0.0, 0.002)
    (tc1, _), imp1 = contact_params(1.0, 0.002)
    assert tc0 == pytest.approx(0.005) and tc1 == pytest.approx(0.04) and imp1[0] < imp0[0]
    from ragno.twin.engine import SimEngine

    z = {}
    for soft in (0.0, 1.0):
        e = SimEngine(
            parse_scenario(f"name: s\nduration: 1\nterrain: {{kind: flat, softness: {soft}}}\n")
        )
        z[soft] = e.feet_world()[:, 2].mean()
    assert z[0.0] - ROBOT.foot_radius > -0.0005  # rigid: under half a mm
    assert z[1.0] < z[0.0] - 0.003  # soft: the feet sink millimetres


def test_start_pose_sits_on_the_ground_of_any_terrain():
    for text in (
        "{kind: flat}",
        "{kind: slope, angle_deg: 15, axis: y}",
        "{kind: steps, height: 0.05, at_x: [0.3]}",
    ):
        sm = build_model(parse_scenario(f"name: a\nduration: 1\nterrain: {text}\n").terrain)
        d = mujoco.MjData(sm.model)
        place_standing(sm, d, Start(x=0.5, y=0.2, yaw_deg=30), kinematics.standing_joints())
        feet = d.site_xpos[sm.foot_sites]
        ground = [ground_height(sm, d, x, y) for x, y, _ in feet]
        gap = feet[:, 2] - ROBOT.foot_radius - np.array(ground)
        assert gap.min() >= 0.0 and gap.max() < 0.02, (text, gap)
        yaw = kinematics.matrix_rpy(d.xmat[sm.torso].reshape(3, 3))[2]
        assert yaw == pytest.approx(math.radians(30), abs=0.05)


@pytest.mark.parametrize(
    "terrain",
    [
        Terrain(kind="slope", angle_deg=10, axis="x", at=0.3),
        Terrain(kind="slope", angle_deg=-10, axis="x", at=0.3),
        Terrain(kind="slope", angle_deg=-7, axis="-y", at=0.2),
        Terrain(kind="slope", angle_deg=-12, axis="x"),
        Terrain(kind="steps", height=-0.05, at_x=(0.45,)),
        Terrain(kind="steps", height=0.05, at_x=(0.45, 0.75)),
    ],
    ids=["up-at", "down-at", "down-y-at", "down-whole", "step-down", "stairs"],
)
def test_the_scenario_ground_level_is_the_sim_ground(terrain):
    # the runner's fall and clearance figures and the obstacles' footing read ground_level
    from ragno.scenario import ground_level

    sm = build_model(terrain)
    d = mujoco.MjData(sm.model)
    mujoco.mj_forward(sm.model, d)
    for x, y in [(-0.4, 0.0), (0.1, 0.1), (0.6, -0.2), (1.2, 0.3), (0.0, -0.7), (0.3, 0.9)]:
        assert ground_level(terrain, x, y) == pytest.approx(ground_height(sm, d, x, y), abs=1e-6)
