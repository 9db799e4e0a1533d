"""Foot paths: stance feet carried by the body twist (exact SE(2)), swing feet on a lifted arc.

Positions are in the gait frame G (ground-aligned, origin at the body origin, z along
the ground normal). A stance foot is fixed on the ground, so in G it moves by the
inverse of the body motion. A swing foot is blended *incrementally* towards its target:
each tick it covers the fraction of the remaining distance that the `ease` profile
says, so a target that moves mid-swing (a new command) bends the path but never makes a
foot jump, and the foot lands on the target exactly when the swing ends.
"""

from __future__ import annotations

import math

import numpy as np


def body_motion(twist, tau):
    """(dx, dy, dyaw) arrays the body moves in time tau under constant twists (..., 3).

    Broadcasts twist (..., 3) against tau (...); the exact SE(2) exponential.
    """
    tw = np.asarray(twist, dtype=float)
    tau = np.asarray(tau, dtype=float)
    vx, vy, wz = tw[..., 0], tw[..., 1], tw[..., 2]
    th = wz * tau
    small = np.abs(th) < 1e-9
    w = np.where(small, 1.0, wz)
    s, c = np.sin(th), np.cos(th)
    dx = np.where(small, vx * tau, (s * vx - (1 - c) * vy) / w)
    dy = np.where(small, vy * tau, ((1 - c) * vx + s * vy) / w)
    return dx, dy, th


def carry(points, twist, tau) -> np.ndarray:
    """World-fixed points (..., 3) seen from the body after it moved for tau (G frame).

    Negative tau runs the motion backwards (where a stance foot was tau ago). twist
    (..., 3) and tau (...) broadcast against the points' leading axes.
    """
    p = np.asarray(points, dtype=float)
    if np.ndim(tau) == 0 and np.shape(twist) == (3,):
        return _carry_one(p, twist, float(tau))
    dx, dy, th = body_motion(twist, tau)
    c, s = np.cos(th), np.sin(th)
    x, y = p[..., 0] - dx, p[..., 1] - dy
    out = np.array(np.broadcast_to(p, np.broadcast_shapes(p.shape, np.shape(x) + (3,))))
    out[..., 0] = c * x + s * y
    out[..., 1] = -s * x + c * y
    return out


def _motion_float(vx: float, vy: float, wz: float, tau: float) -> tuple:
    """(sin, cos of the turn, dx, dy): body_motion's operations for one twist and tau in
    Python floats (libm's sin and cos, which numpy's are: the same bits)."""
    th = wz * tau
    s, c = math.sin(th), math.cos(th)
    if abs(th) < 1e-9:
        return s, c, vx * tau, vy * tau
    return s, c, (s * vx - (1 - c) * vy) / wz, ((1 - c) * vx + s * vy) / wz


def _carry_one(p: np.ndarray, twist, tau: float) -> np.ndarray:
    """carry for one twist (3,) and one tau (the engine's every tick): the same
    operations in Python floats (libm's sin and cos, which numpy's are), so the same
    bits without numpy's overhead on 0-d arrays."""
    vx, vy, wz = (float(v) for v in twist)
    s, c, dx, dy = _motion_float(vx, vy, wz, tau)
    if p.ndim == 2 and p.shape[0] and p.shape[1] == 3:  # a few points: floats throughout
        rows = [(px - dx, py - dy, pz) for px, py, pz in p.tolist()]
        return np.array([(c * x + s * y, -s * x + c * y, z) for x, y, z in rows])
    x, y = p[..., 0] - dx, p[..., 1] - dy
    out = p.copy()
    out[..., 0] = c * x + s * y
    out[..., 1] = -s * x + c * y
    return out


def carry_legs(p: np.ndarray, twist, taus) -> np.ndarray:
    """carry of each point p[i] (n, 3) by one twist (3,) over its own taus[i] (n,): the
    same operations in Python floats, point by point (so the same bits: libm's sin and
    cos are numpy's), without the broadcasting's overhead (the governor's every tick)."""
    vx, vy, wz = (float(v) for v in twist)
    out = np.array(p, dtype=float)
    rows = zip(np.asarray(taus, dtype=float).tolist(), out.tolist(), strict=True)
    for i, (tau, (px, py, _)) in enumerate(rows):
        s, c, dx, dy = _motion_float(vx, vy, wz, tau)
        x, y = px - dx, py - dy
        out[i, 0] = c * x + s * y
        out[i, 1] = -s * x + c * y
    return out


def ease(u):
    """Swing progress 0..1 along the ground: smoothstep, zero speed at both ends.

    Its peak speed is 1.5x the mean (min-jerk's is 1.875x): the tripod swing foot moves
    at the body speed on average, so the peak is what meets the servo speed limit.
    """
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _ease_float(u: float) -> float:
    """ease of one float, in Python floats: the same operations (np.clip is
    min(max(u, 0), 1), NaN kept), so the same bits without numpy's overhead on a scalar."""
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


def lift(u):
    """Foot lift profile 0..1..0: a half sine, so the foot leaves and meets the ground
    moving vertically (clears the ground first, lands straight down on the switch)."""
    return np.sin(np.pi * np.clip(u, 0.0, 1.0))


def lift_float(u: float) -> float:
    """lift of one float in Python floats (np.clip as min/max, libm's sin as numpy's):
    the same bits without numpy's overhead on a scalar."""
    return math.sin(math.pi * min(max(u, 0.0), 1.0))


def touchdown_point(neutral, twist, stance_time) -> np.ndarray:
    """AEP: where a foot must land so its stance is centred on `neutral` (..., 3)."""
    return carry(neutral, twist, -0.5 * np.asarray(stance_time))


def swing_step(base, target, u_prev: float, u: float) -> np.ndarray:
    """Advance a swing's ground-level base point (3,) from progress u_prev to u.

    Covers the `ease` fraction of the *remaining* way to `target`: continuous for any
    target, exact arrival at u = 1. The caller adds the lift on z.
    """
    frac = swing_fraction(float(u_prev), float(u))
    b = np.asarray(base, dtype=float)
    return b + (np.asarray(target, dtype=float) - b) * frac


def swing_fraction(u_prev: float, u: float) -> float:
    """The share of the remaining way to its target a swing covers from progress u_prev
    to u (`swing_step`): 1 once the ease has arrived."""
    s0, s1 = _ease_float(u_prev), _ease_float(u)
    return 1.0 if s0 >= 1.0 - 1e-12 else (s1 - s0) / (1.0 - s0)
