"""Ragno's MuJoCo model (MJCF) from ragno.robot.geometry and the MD-H table, on a terrain.

Each leg is a chain of MD-H bodies: the coxa body sits at `leg_base_transform(i)` (A_1 has
no fixed part), femur, tibia and foot follow `kinematics.mdh_fixed_poses(side)`, i.e.
Rx(alpha_{i-1})·Tx(a_{i-1})·Rz(theta_offset_i)·Tz(d_i), each with a hinge about its local
z. The foot point (MD-H frame 4) is the centre of the foot sphere and of the foot site.
Only feet, tibiae and the body collide, and only with the ground (few contacts, fast).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ragno.robot import kinematics
from ragno.robot.geometry import LEG_NAMES, ROBOT, SIDES, leg_base_transform, link_inertial
from ragno.scenario import Start, Terrain
from ragno.twin.servos import HS645MG, ServoParams
from ragno.twin.terrain import TERRAIN_GROUP, TerrainModel, build_terrain

ROBOT_BITS = 'contype="2" conaffinity="1"'  # see terrain.GROUND_BITS
VISUAL = 'contype="0" conaffinity="0" group="1"'
JOINTS = ("coxa", "femur", "tibia")
SWITCH_MARGIN = 0.003  # m: the touch zone reaches this far beyond the foot sphere


def _f(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def _quat_of_matrix(r: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, dtype=float).ravel())
    return q


def _inertial(j: int, side: str) -> str:
    inert = link_inertial(j, side)
    return (
        f'<inertial pos="{_f(inert.com)}" mass="{inert.mass:.6g}" '
        f'diaginertia="{_f(inert.inertia)}"/>'
    )


def _leg(i: int, servo: ServoParams) -> str:
    name, side = LEG_NAMES[i], SIDES[i]
    base = leg_base_transform(i)
    poses = kinematics.mdh_fixed_poses(side)
    lim = kinematics.JOINT_LIMITS
    radius = ROBOT.link_radius
    foot_pos = poses[3][0]
    lengths = (ROBOT.leg.l1, ROBOT.leg.l2)
    joint_attrs = f'damping="{servo.damping:.6g}" armature="{servo.armature:.6g}" limited="true"'
    out = []
    for j in range(3):
        if j == 0:
            pos, quat = base[:3, 3], _quat_of_matrix(base[:3, :3])
        else:
            pos, quat = poses[j]
        lo, hi = lim[j, 0] - servo.limit_margin, lim[j, 1] + servo.limit_margin
        jn = f"{name}_{JOINTS[j]}"
        out.append(f'<body name="{jn}" pos="{_f(pos)}" quat="{_f(quat)}">')
        out.append(
            f'<joint name="{jn}" type="hinge" axis="0 0 1" range="{lo:.9g} {hi:.9g}" '
            f"{joint_attrs}/>"
        )
        out.append(_inertial(j, side))
        if j < 2:
            out.append(
                f'<geom name="{jn}_link" type="capsule" size="{radius[j]:.4g}" '
                f'fromto="0 0 0 {lengths[j]:.6g} 0 0" material="link" {VISUAL}/>'
            )
    # The tibia (body 3) carries the foot point, MD-H frame 4 (q4 = 0, a fixed frame).
    tip = np.asarray(foot_pos)
    shaft_end = tip * (1 - 0.02 / np.linalg.norm(tip))  # stop short of the foot sphere
    out.append(
        f'<geom name="{name}_tibia_link" type="capsule" size="{radius[2]:.4g}" '
        f'fromto="0 0 0 {_f(shaft_end)}" material="link" {ROBOT_BITS}/>'
    )
    out.append(
        f'<geom name="{name}_foot" type="sphere" size="{ROBOT.foot_radius:.6g}" '
        f'pos="{_f(tip)}" material="foot" {ROBOT_BITS} condim="3"/>'
    )
    out.append(
        f'<site name="{name}_foot" type="sphere" '
        f'size="{ROBOT.foot_radius + SWITCH_MARGIN:.6g}" pos="{_f(tip)}" group="3"/>'
    )
    out.append("</body></body></body>")
    return "\n".join(out)


def _camera_xyaxes() -> np.ndarray:
    """MuJoCo camera axes (x right, y up, looking along -z) from the robot's camera rpy."""
    r = kinematics.rpy_matrix(np.asarray(ROBOT.camera.rpy))
    return np.concatenate([r @ [0.0, -1.0, 0.0], r @ [0.0, 0.0, 1.0]])


def mjcf(
    terrain: TerrainModel,
    timestep: float = 0.002,
    servo: ServoParams = HS645MG,
    solver_iterations: int = 50,
    offscreen: tuple[int, int] = (640, 480),
) -> str:
    """The complete MJCF document of Ragno standing on `terrain`."""
    body = ROBOT.body
    cam = ROBOT.camera
    legs = "\n".join(_leg(i, servo) for i in range(len(LEG_NAMES)))
    actuators = "\n".join(
        f'<motor name="{n}_{j}" joint="{n}_{j}" gear="1" ctrllimited="true" '
        f'ctrlrange="{-servo.stall_torque:.6g} {servo.stall_torque:.6g}"/>'
        for n in LEG_NAMES
        for j in JOINTS
    )
    touch = "\n".join(f'<touch name="{n}_switch" site="{n}_foot"/>' for n in LEG_NAMES)
    half = np.asarray(ROBOT.body_size) / 2
    return f"""<mujoco model="ragno">
<compiler angle="radian" autolimits="true"/>
<option timestep="{timestep:.6g}" integrator="implicitfast" solver="Newton"
        iterations="{solver_iterations}" ls_iterations="20" tolerance="1e-8"
        cone="elliptic" impratio="10"/>
<size memory="8M"/>
<statistic extent="1" center="0 0 0.05"/>
<visual><global offwidth="{max(offscreen[0], 640)}" offheight="{max(offscreen[1], 480)}"/>
  <!-- near/far are fractions of the extent (1 m): the ground 5 cm ahead must not clip;
       the sun's shadow map over a quarter of the extent: over all of it (half of it) a
       slope's own shadow speckled the camera's floor in 7 of 60 poses on a 10 deg slope
       (shadow acne, up to thousands of dark pixels a frame: false obstacles); none now.
       The front camera saw almost no cast shadow before either (a box's: < 30 pixels). -->
  <map znear="0.005" zfar="50" shadowclip="0.25"/><quality shadowsize="1024"/></visual>
<asset>
{terrain.assets}
<material name="body" rgba="0.2 0.25 0.3 1"/>
<material name="link" rgba="0.75 0.75 0.78 1"/>
<material name="foot" rgba="0.1 0.1 0.1 1"/>
</asset>
<worldbody>
<light name="sun" pos="0 0 3" dir="0 0.3 -1" directional="true" diffuse="0.8 0.8 0.8"/>
{terrain.geoms}
<body name="torso" pos="0 0 {ROBOT.body_height + 0.01:.6g}">
<freejoint name="root"/>
<inertial pos="{_f(body.com)}" mass="{body.mass:.6g}" diaginertia="{_f(body.inertia)}"/>
<geom name="torso" type="box" size="{_f(half)}" material="body" {ROBOT_BITS}/>
<site name="imu" pos="0 0 0" size="0.005" group="3"/>
<camera name="front" pos="{_f(cam.position)}" xyaxes="{_f(_camera_xyaxes())}"
        fovy="{cam.fovy_deg:.6g}"/>
{legs}
</body>
</worldbody>
<actuator>
{actuators}
</actuator>
<sensor>
{touch}
<accelerometer name="accel" site="imu"/>
<gyro name="gyro" site="imu"/>
</sensor>
</mujoco>
"""


@dataclass
class SimModel:
    """A compiled model and the addresses the sim reads every step."""

    model: mujoco.MjModel
    terrain: TerrainModel
    joint_qpos: slice  # the 18 hinge angles in qpos, leg-major 3*i + j
    touch: slice  # 6 foot-switch forces in sensordata
    imu: slice  # accelerometer (3) then gyro (3) in sensordata
    foot_sites: np.ndarray
    torso: int


def _contiguous(adrs, what: str) -> slice:
    adrs = [int(a) for a in adrs]
    if adrs != list(range(adrs[0], adrs[0] + len(adrs))):
        raise RuntimeError(f"{what} are not contiguous in the model: {adrs}")
    return slice(adrs[0], adrs[0] + len(adrs))


def build_model(
    terrain: Terrain,
    timestep: float = 0.002,
    servo: ServoParams = HS645MG,
    start: Start | None = None,
    offscreen: tuple[int, int] = (640, 480),
    solver_iterations: int = 50,
) -> SimModel:
    start = start or Start()
    tm = build_terrain(terrain, timestep, (start.x, start.y))
    m = mujoco.MjModel.from_xml_string(mjcf(tm, timestep, servo, solver_iterations, offscreen))
    if tm.hfield is not None:
        m.hfield_data[:] = tm.hfield.ravel()
    names = [f"{n}_{j}" for n in LEG_NAMES for j in JOINTS]
    jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    sens = lambda n: m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, n)]  # noqa: E731
    touch = _contiguous([sens(f"{n}_switch") for n in LEG_NAMES], "touch sensors")
    acc = int(sens("accel"))
    if int(sens("gyro")) != acc + 3:
        raise RuntimeError("gyro must follow the accelerometer in sensordata")
    return SimModel(
        model=m,
        terrain=tm,
        joint_qpos=_contiguous(m.jnt_qposadr[jids], "joint angles"),
        touch=touch,
        imu=slice(acc, acc + 6),
        foot_sites=np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{n}_foot") for n in LEG_NAMES]
        ),
        torso=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso"),
    )


def log_warnings(log: logging.Logger) -> None:
    """MuJoCo's warnings into `log` (it would print them and append to MUJOCO_LOG.TXT in the
    working directory)."""
    mujoco.set_mju_user_warning(lambda text: log.warning("mujoco: %s", text.strip()))


def ground_height(sm: SimModel, data: mujoco.MjData, x: float, y: float, top: float = 5.0) -> float:
    """Height of the ground below (x, y): a ray cast against the terrain geoms only."""
    groups = np.zeros(6, dtype=np.uint8)
    groups[TERRAIN_GROUP] = 1
    gid = np.zeros(1, dtype=np.int32)
    dist = mujoco.mj_ray(
        sm.model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), groups, 1, -1, gid
    )
    return top - dist if dist >= 0 else -math.inf


def place_standing(
    sm: SimModel, data: mujoco.MjData, start: Start, q18: np.ndarray, clearance: float = 0.001
) -> None:
    """Put the robot at the start, its body parallel to the ground under its feet.

    The body's tilt and height come from a plane fitted to the ground below the six
    nominal feet, then the body is lifted until the lowest foot clears the ground by
    `clearance`; the sim then lets it settle.
    """
    m = sm.model
    mujoco.mj_resetData(m, data)
    mujoco.mj_kinematics(m, data)
    yaw = math.radians(start.yaw_deg)
    feet_b = kinematics.feet_body(q18)
    c, s = math.cos(yaw), math.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    xy = feet_b[:, :2] @ rz[:2, :2].T + [start.x, start.y]
    h = np.array([ground_height(sm, data, px, py) for px, py in xy])
    h = np.where(np.isfinite(h), h, 0.0)
    a = np.column_stack([xy, np.ones(6)])
    gx, gy, _ = np.linalg.lstsq(a, h, rcond=None)[0]
    n = np.array([-gx, -gy, 1.0]) / math.sqrt(1 + gx * gx + gy * gy)
    # Body frame: z along the ground normal, x the start heading projected on the ground.
    fwd = rz[:, 0] - n * (rz[:, 0] @ n)
    fwd /= np.linalg.norm(fwd)
    rot = np.column_stack([fwd, np.cross(n, fwd), n])
    feet_rel = feet_b @ rot.T  # foot points minus body origin
    ground0 = np.array([ground_height(sm, data, start.x + p[0], start.y + p[1]) for p in feet_rel])
    ground0 = np.where(np.isfinite(ground0), ground0, h)
    z = np.max(ground0 + ROBOT.foot_radius + clearance - feet_rel[:, 2])
    data.qpos[0:3] = (start.x, start.y, z)
    data.qpos[3:7] = _quat_of_matrix(rot)
    data.qpos[sm.joint_qpos] = q18
    data.qvel[:] = 0.0
    mujoco.mj_forward(m, data)
