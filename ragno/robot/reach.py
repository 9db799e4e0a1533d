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
    sx, _, sz = ROBOT.body_size
    corners = np.array([[sx / 2, 0.0, -sz / 2], [-sx / 2, 0.0, -sz / 2]]) @ _rot(pitch).T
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


# posture_for's grid: body raised/lowered and pitched about its origin
POSTURE_DZ = tuple(round(-0.03 + 0.005 * k, 4) for k in range(15))  # -0.03 .. +0.04 m
POSTURE_PITCH_DEG = tuple(range(-20, 21, 2))


def _posture_grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    dz, p = np.meshgrid(np.array(POSTURE_DZ), np.radians(POSTURE_PITCH_DEG), indexing="ij")
    dz, p = dz.ravel(), p.ravel()
    cost = np.abs(dz) / COST_HEIGHT + np.degrees(np.abs(p)) / COST_PITCH_DEG
    order = np.argsort(cost, kind="stable")
    return dz[order], p[order], cost[order]


_GRID = _posture_grid()


def moved_points(points: np.ndarray, dz, pitch) -> np.ndarray:
    """Body-frame points (..., 3) seen from the body raised dz and pitched by `pitch` more
    (about its origin): (k, ..., 3) for k candidates."""
    dz, pitch = np.atleast_1d(dz), np.atleast_1d(pitch)
    c, s = np.cos(pitch), np.sin(pitch)
    x, y = points[..., 0][None], points[..., 1][None]
    z = points[..., 2][None] - dz.reshape((-1,) + (1,) * (points.ndim - 1))
    cc, ss = (a.reshape((-1,) + (1,) * (points.ndim - 1)) for a in (c, s))
    return np.stack([cc * x - ss * z, np.broadcast_to(y, z.shape), ss * x + cc * z], axis=-1)


def posture_for(
    feet: np.ndarray, stance: np.ndarray, leg: int, points
) -> tuple[float, float] | None:
    """(dz, dpitch): the least body move (raise dz m, pitch dpitch rad more, positive nose
    down) after which the stance feet (6, 3, body frame) stay reachable and leg `leg`
    reaches every one of `points` ((k, 3), body frame now). (0, 0) if it already does;
    None if no move on the grid does."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    feet = np.asarray(feet, dtype=float)
    need = np.asarray(stance, bool).copy()
    need[leg] = False
    now = np.repeat(feet[None], len(pts), axis=0)
    now[:, leg] = pts
    ok = kinematics.joints_from_feet_body(now, raise_on_error=False)[1]
    if ok[:, leg].all() and ok[:, need].all():
        return 0.0, 0.0  # as it stands
    dz, pitch, _ = _GRID
    # one pose per (candidate, point): the stance feet moved, leg `leg` at that point
    fm = moved_points(feet, dz, pitch)  # (n, 6, 3)
    pm = moved_points(pts, dz, pitch)  # (n, k, 3)
    poses = np.repeat(fm[:, None], len(pts), axis=1)  # (n, k, 6, 3)
    poses[:, :, leg] = pm
    _, ok = kinematics.joints_from_feet_body(poses, raise_on_error=False)  # (n, k, 6)
    good = ok[:, :, leg].all(axis=1) & ok[:, :, need].all(axis=(1, 2))
    k = np.flatnonzero(good)
    return (float(dz[k[0]]), float(pitch[k[0]])) if len(k) else None
