"""The legs' vertical reach: which step heights a foot can reach at which body heights and pitches.

With the servo limits (0.9-2.1 ms, `kinematics.JOINT_LIMITS`), a foot over its neutral
point reaches a vertical band of about 80 mm in the body frame (from ~25 mm to ~106 mm
below the hips). On flat ground the body stands 73 mm up and a foot lifts at most ~40 mm;
a 0.08 m step cannot be reached with the body level at any height that still keeps the
other feet on the lower ground. Pitching the body nose up raises the front hips and
lowers the rear ones, which is what makes the step reachable (`climb_posture`). The same
holds downwards for a step down, nose down.

Conventions: heights are world z relative to the ground under the body origin; `pitch`
is the body's pitch in the robot's rpy convention (positive nose down: a climb pitches
negative); the body origin stands `h` above the ground. docs/kinematics.md has the table
(`reach_table`) and how the gait uses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ragno.robot import kinematics
from ragno.robot.geometry import NEUTRAL_STANCE, ROBOT

Z_SPAN = (-0.20, 0.20)  # m: the world heights searched for a foot
Z_SAMPLES = 801  # 0.5 mm apart
FRONT, MIDDLE, REAR = (0, 3), (1, 4), (2, 5)
CLEARANCE = 0.01  # m: a foot apex kept this far above an edge it must clear
HEIGHTS = tuple(round(0.050 + 0.0025 * k, 4) for k in range(25))  # 0.05 .. 0.11 m
PITCHES_DEG = tuple(range(-20, 21))  # the pitch grid of `climb_posture`, degrees
# climb_posture's trade: 20 mm of height change weighs as much as 10 degrees of pitch (a
# high body leaves the lower feet at the end of their reach, a pitched one the rear feet)
COST_HEIGHT, COST_PITCH_DEG = 0.02, 10.0


@dataclass(frozen=True)
class Band:
    """Per leg, the world heights (m, relative to the ground under the body origin) its foot
    reaches over its neutral point: lo[i] .. hi[i] (nan: none)."""

    lo: np.ndarray
    hi: np.ndarray


def _rot(pitch: float) -> np.ndarray:
    return kinematics.rpy_matrix(np.array([0.0, pitch, 0.0]))


def feet_xy(pitch: float, forward: float = 0.0) -> np.ndarray:
    """(6, 2) world xy of the feet over their neutral points with the body pitched (the
    neutral stance turned with the body, as the gait keeps the feet under their hips along
    the ground normal), moved `forward` m along body x."""
    n = NEUTRAL_STANCE.copy()
    n[:, 0] += forward
    return (n @ _rot(pitch).T)[:, :2]


@lru_cache(maxsize=4096)
def _band(h: float, pitch: float, forward: float) -> Band:
    r = _rot(pitch)
    zs = np.linspace(*Z_SPAN, Z_SAMPLES)
    xy = feet_xy(pitch, forward)
    world = np.empty((Z_SAMPLES, 6, 3))
    world[:, :, :2] = xy[None]
    world[:, :, 2] = zs[:, None] + ROBOT.foot_radius  # the foot sphere on that ground
    body = (world - np.array([0.0, 0.0, h])) @ r  # body <- world: R^T p, row vectors
    _, ok = kinematics.joints_from_feet_body(body, raise_on_error=False)
    lo, hi = np.full(6, math.nan), np.full(6, math.nan)
    for i in range(6):
        k = np.flatnonzero(ok[:, i])
        if len(k):
            lo[i], hi[i] = zs[k[0]], zs[k[-1]]
    return Band(lo, hi)


def band(h: float, pitch: float = 0.0, forward: float = 0.0) -> Band:
    """The ground heights each foot can stand on (its sphere touching), body origin h above
    the ground under it, pitched `pitch` rad, feet `forward` m ahead of neutral along body x.
    Cached to 0.1 mm and 0.01 degree."""
    return _band(round(h, 4), round(pitch, 4), round(forward, 4))


def highest_step(h: float, pitch: float = 0.0, legs=FRONT, forward: float = 0.0) -> float:
    """The highest ground (m) `legs` can put a foot on while the other legs stand on the
    lower ground (z = 0): nan if the others cannot stand there."""
    b = band(h, pitch, forward)
    others = [i for i in range(6) if i not in legs]
    if not all(b.lo[i] <= 0.0 <= b.hi[i] for i in others):
        return math.nan
    return float(min(b.hi[i] for i in legs))


def deepest_step(h: float, pitch: float = 0.0, legs=FRONT, forward: float = 0.0) -> float:
    """The lowest ground (m, negative) `legs` can reach down to with the others on z = 0."""
    b = band(h, pitch, forward)
    others = [i for i in range(6) if i not in legs]
    if not all(b.lo[i] <= 0.0 <= b.hi[i] for i in others):
        return math.nan
    return float(max(b.lo[i] for i in legs))


def body_clearance(h: float, pitch: float) -> float:
    """Height (m) of the lowest point of the body box's underside above the ground it
    stands over (z = 0)."""
    sx = ROBOT.body_size[0]
    z = ROBOT.body_bottom
    corners = np.array([[sx / 2, 0.0, z], [-sx / 2, 0.0, z]]) @ _rot(pitch).T
    return float(h + corners[:, 2].min())


@dataclass(frozen=True)
class Posture:
    """A body height and pitch for a step, with what it reaches."""

    h: float  # m, body origin above the lower ground
    pitch: float  # rad, positive nose down
    reach: float  # m: the highest (or lowest) ground the legs reach there

    @property
    def pitch_deg(self) -> float:
        return math.degrees(self.pitch)


def climb_posture(step: float, legs=FRONT, nominal_h: float | None = None) -> Posture | None:
    """The posture, least far from level at the nominal height (COST_*), from which `legs` can
    put a foot on a step `step` m up (negative: down), `CLEARANCE` included, with the other
    feet on the ground they stand on and the body box above it. None: out of reach."""
    h0 = ROBOT.body_height if nominal_h is None else nominal_h
    need = step + math.copysign(CLEARANCE, step) if step else 0.0
    best, best_cost = None, math.inf
    for p_deg in PITCHES_DEG:
        pitch = math.radians(p_deg)
        for h in HEIGHTS:
            cost = abs(h - h0) / COST_HEIGHT + abs(p_deg) / COST_PITCH_DEG
            if cost >= best_cost or body_clearance(h, pitch) < CLEARANCE:
                continue
            r = highest_step(h, pitch, legs) if step >= 0 else deepest_step(h, pitch, legs)
            if math.isnan(r) or (r < need if step >= 0 else r > need):
                continue
            best, best_cost = Posture(h, pitch, r), cost
    return best


def reach_table(heights=(0.06, 0.073, 0.08, 0.09, 0.10), pitches_deg=(0, -5, -10, -15)):
    """Rows (h, pitch_deg, highest step front/middle/rear, deepest step front with nose
    down by the same angle): the figure of docs/kinematics.md."""
    rows = []
    for h in heights:
        for p in pitches_deg:
            up = [highest_step(h, math.radians(p), legs) for legs in (FRONT, MIDDLE, REAR)]
            down = deepest_step(h, math.radians(-p), FRONT)
            rows.append((h, p, *up, down))
    return rows
