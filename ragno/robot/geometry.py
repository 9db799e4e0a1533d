"""Ragno's geometry and mass model, once: kinematics, the MuJoCo model and the viewer read it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# The paper gives the leg (section 3) but its Fig. 5 (body dimensions) is missing.
# The body below is our choice for a Ragno-class robot (~2 kg, HS-645MG servos, walked
# 0.16 m/s, climbed 0.08 m); docs/kinematics.md has the top view and the reasoning.

LEG_NAMES: tuple[str, ...] = ("lf", "lm", "lr", "rf", "rm", "rr")
SIDES: tuple[str, ...] = ("left", "left", "left", "right", "right", "right")
# Neighbouring legs on the same side: the pairs the mutual-collision check looks at.
ADJACENT_LEGS: tuple[tuple[int, int], ...] = ((0, 1), (1, 2), (3, 4), (4, 5))
# The two alternating tripods (tripod gait) and the leg order of the wave gait.
TRIPODS: tuple[tuple[int, ...], tuple[int, ...]] = ((0, 2, 4), (1, 3, 5))
WAVE_ORDER: tuple[int, ...] = (5, 4, 3, 2, 1, 0)  # rr rm rf lr lm lf: back to front


@dataclass(frozen=True)
class LegGeometry:
    """Link lengths of one leg (paper, section 3), metres. Same for all six legs."""

    l1: float = 0.0323  # coxa: hip-yaw axis to hip-pitch axis
    l2: float = 0.0450  # femur: hip-pitch axis to knee axis
    l3: float = 0.0700  # tibia: knee axis to foot point
    d: float = 0.0193  # lateral offset of the tibia (d4 in the MD-H table)


@dataclass(frozen=True)
class LegMount:
    """Where leg base frame i sits on the body.

    `position` is the origin of MD-H frame 0 (on the hip-yaw axis) in the body frame;
    `yaw` is the direction, from body x about body z, of the base frame's x axis (the leg
    points along it when q1 = 0). Right legs: base z = body z (up). Left legs: base z
    points down (the left MD-H frames are the mirror image of the right ones, see
    docs/kinematics.md), so the left base frame is Rz(yaw)·Rx(pi).
    """

    name: str
    side: str
    position: tuple[float, float, float]
    yaw: float


@dataclass(frozen=True)
class Inertial:
    """Mass (kg), centre of mass (m) and principal inertia (kg m^2, about the CoM).

    For links, `com` and the inertia axes are in the right-leg MD-H link frame; the left
    leg uses the mirror (z -> -z, which leaves a diagonal inertia unchanged): see
    `link_inertial`.
    """

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]


def _box_inertia(m: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return (m * (sy**2 + sz**2) / 12, m * (sx**2 + sz**2) / 12, m * (sx**2 + sy**2) / 12)


SERVO_MASS = 0.055  # HS-645MG, kg


@dataclass(frozen=True)
class CameraMount:
    """Front camera. The optical axis is the camera frame's x axis (forward), y left, z up.

    `rpy` = (roll, pitch, yaw) of that frame in the body frame (R = Rz·Ry·Rx); a positive
    pitch looks down. MuJoCo cameras look along their -z with y up: the sim converts.
    """

    position: tuple[float, float, float] = (0.125, 0.0, 0.020)
    rpy: tuple[float, float, float] = (0.0, math.radians(15.0), 0.0)
    fovy_deg: float = 45.0  # vertical field of view
    width: int = 320
    height: int = 240


@dataclass(frozen=True)
class Standing:
    """The nominal standing pose.

    Each foot at q1 = 0 (centred in the hip-yaw range): `reach` from the hip-yaw axis along
    the base x axis, the tibia offset d sideways, `foot_drop` below the hip (base frame:
    (reach, -d, -foot_drop) right, (reach, -d, +foot_drop) left). The foot point is the
    centre of the foot sphere, so the body origin stands at
    `body_height = foot_drop + mount height + foot radius` above flat ground.
    """

    reach: float = 0.070
    foot_drop: float = 0.065


@dataclass(frozen=True)
class RobotModel:
    """Everything geometric about Ragno. One instance: `ROBOT`."""

    leg: LegGeometry = field(default_factory=LegGeometry)
    legs: tuple[LegMount, ...] = ()
    body_size: tuple[float, float, float] = (0.24, 0.16, 0.05)  # box, x y z, m
    body: Inertial = Inertial(1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    # links[j] is the link moved by joint j (coxa, femur, tibia), see Inertial.
    links: tuple[Inertial, ...] = ()
    # Capsule radius of each link for the leg-collision check (servo cases, tibia tube).
    link_radius: tuple[float, float, float] = (0.012, 0.012, 0.006)
    foot_radius: float = 0.008
    camera: CameraMount = field(default_factory=CameraMount)
    stand: Standing = field(default_factory=Standing)

    @property
    def n_legs(self) -> int:
        return len(self.legs)

    @property
    def total_mass(self) -> float:
        return self.body.mass + self.n_legs * sum(link.mass for link in self.links)

    @property
    def body_height(self) -> float:
        """Standing height of the body origin above flat ground, m."""
        return self.stand.foot_drop - self.legs[0].position[2] + self.foot_radius


def _make_robot() -> RobotModel:
    leg = LegGeometry()
    # Mounts: front and rear hips at the chamfered corners, middle hips at the side
    # edges. Front/rear legs splay 55 deg from the body axis: a body-x stride is then
    # mostly a hip-yaw swing rather than a reach change, which the knee's 135 deg servo
    # travel limits (a sweep over splay/reach/drop gave +-0.06 m in x, +-0.05 m in y).
    xf, yf, ym, splay = 0.100, 0.065, 0.080, 55.0
    spec = {
        "lf": ("left", (xf, yf), splay),
        "lm": ("left", (0.0, ym), 90.0),
        "lr": ("left", (-xf, yf), 180.0 - splay),
        "rf": ("right", (xf, -yf), -splay),
        "rm": ("right", (0.0, -ym), -90.0),
        "rr": ("right", (-xf, -yf), splay - 180.0),
    }
    legs = tuple(
        LegMount(n, spec[n][0], (spec[n][1][0], spec[n][1][1], 0.0), math.radians(spec[n][2]))
        for n in LEG_NAMES
    )
    # Masses: 18 HS-645MG servos (55 g) dominate. The 6 hip-yaw servos sit in the body;
    # link 1 carries the hip-pitch servo, link 2 the knee servo. Total ~2.0 kg.
    body_mass = 6 * SERVO_MASS + 0.70  # frame plates, boards, battery, camera
    sx, sy, sz = 0.24, 0.16, 0.05
    body = Inertial(body_mass, (0.0, 0.0, 0.0), _box_inertia(body_mass, sx, sy, sz))
    m1, m2, m3 = SERVO_MASS + 0.010, SERVO_MASS + 0.015, 0.025
    links = (
        # coxa bracket + hip-pitch servo, whose case sits near the hip-pitch axis
        Inertial(m1, (0.7 * leg.l1, 0.0, 0.0), _box_inertia(m1, leg.l1, 0.020, 0.038)),
        # femur brackets + knee servo near the knee
        Inertial(m2, (0.6 * leg.l2, 0.0, 0.0), _box_inertia(m2, leg.l2, 0.020, 0.040)),
        # tibia: a light tube from the knee to the foot (offset d at its end)
        Inertial(m3, (0.5 * leg.l3, 0.0, 0.5 * leg.d), _box_inertia(m3, leg.l3, 0.012, 0.012)),
    )
    return RobotModel(leg=leg, legs=legs, body_size=(sx, sy, sz), body=body, links=links)


ROBOT: RobotModel = _make_robot()


def leg_index(leg: int | str) -> int:
    """Leg index 0..5 from an index or a name (lf lm lr rf rm rr)."""
    if isinstance(leg, str):
        try:
            return LEG_NAMES.index(leg)
        except ValueError:
            raise ValueError(f"unknown leg {leg!r}; legs are {', '.join(LEG_NAMES)}") from None
    i = int(leg)
    if not 0 <= i < len(LEG_NAMES):
        raise ValueError(f"leg index {i} out of range 0..{len(LEG_NAMES) - 1}")
    return i


def _base_rotation(mount: LegMount) -> np.ndarray:
    c, s = math.cos(mount.yaw), math.sin(mount.yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if mount.side == "left":
        return rz @ np.diag([1.0, -1.0, -1.0])  # Rx(pi): base z points down
    return rz


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


# The mounts never change, so the base frames and the standing feet are computed once
# here (the gait asks for them dozens of times a tick); read-only, and the public
# functions below hand out copies because callers edit what they get (e.g. the feet).
_BASE_ROTATIONS: tuple[np.ndarray, ...] = tuple(_frozen(_base_rotation(m)) for m in ROBOT.legs)


def _base_transform(i: int) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _BASE_ROTATIONS[i]
    t[:3, 3] = ROBOT.legs[i].position
    return t


BASE_TRANSFORMS: np.ndarray = _frozen(
    np.stack([_base_transform(i) for i in range(len(ROBOT.legs))])
)
"""(6, 4, 4) body <- leg base transforms, read-only (`leg_base_transforms` gives a copy)."""


def leg_base_rotation(i: int | str) -> np.ndarray:
    """3x3 rotation body <- leg base frame i (right: Rz(yaw); left: Rz(yaw)·Rx(pi))."""
    return _BASE_ROTATIONS[leg_index(i)].copy()


def leg_base_transform(i: int | str) -> np.ndarray:
    """4x4 homogeneous transform body <- leg base frame i (the paper's O_i)."""
    return BASE_TRANSFORMS[leg_index(i)].copy()


def leg_base_transforms() -> np.ndarray:
    """(6, 4, 4) body <- leg base transforms of all legs."""
    return BASE_TRANSFORMS.copy()


def stance_point_base(side: str, reach: float | None = None, drop: float | None = None):
    """The standing foot point of a leg in its own base frame, (3,) array."""
    reach = ROBOT.stand.reach if reach is None else reach
    drop = ROBOT.stand.foot_drop if drop is None else drop
    # Left base z points down, so "below the hip" is +z there.
    z = -drop if side == "right" else drop
    return np.array([reach, -ROBOT.leg.d, z])


def _neutral_stance() -> np.ndarray:
    feet = []
    for i, mount in enumerate(ROBOT.legs):
        p = stance_point_base(mount.side)
        feet.append(_BASE_ROTATIONS[i] @ p + np.asarray(mount.position))
    return np.array(feet)


NEUTRAL_STANCE: np.ndarray = _frozen(_neutral_stance())
"""(6, 3) standing foot points, body frame, read-only (`neutral_stance` gives a copy)."""


def neutral_stance() -> np.ndarray:
    """(6, 3) standing foot points (foot-sphere centres) in the body frame."""
    return NEUTRAL_STANCE.copy()


def link_inertial(j: int, side: str) -> Inertial:
    """Inertial of link j (0 coxa, 1 femur, 2 tibia) in that side's MD-H link frame."""
    link = ROBOT.links[j]
    if side == "right":
        return link
    x, y, z = link.com
    return Inertial(link.mass, (x, y, -z), link.inertia)
