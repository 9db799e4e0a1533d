"""Ragno's servos: their pulse range, the pulse <-> joint angle map and the joint limits.

The pulse range is read from ``schemas/serial_protocol.yaml``, its one declaration, which
the firmware's limits and the bridge's frames come from too.
"""

from __future__ import annotations

import math

import numpy as np
import yaml

from ragno import REPO

with (REPO / "schemas" / "serial_protocol.yaml").open(encoding="utf-8") as _spec:
    _SERIAL_CONSTANTS = yaml.safe_load(_spec)["constants"]

# HS-645MG: 0.9-2.1 ms, neutral 1.5 ms, 45 deg per 400 us (Hitec data sheet), so the
# 1200 us span is 135 deg of travel. Neutral angle per joint is where the servo sits at
# 1500 us; it is chosen so the standing pose is mid-range: coxa straight out, femur
# horizontal, tibia perpendicular to the femur (pointing down).
PULSE_MIN_US, PULSE_NEUTRAL_US, PULSE_MAX_US = (
    float(_SERIAL_CONSTANTS[k]) for k in ("PULSE_MIN_US", "PULSE_NEUTRAL_US", "PULSE_MAX_US")
)
DEG_PER_US = 45.0 / 400.0
RAD_PER_US = math.radians(DEG_PER_US)
NEUTRAL_ANGLE = np.array([0.0, 0.0, -math.pi / 2])  # rad at 1500 us, per joint j
# +1: a longer pulse increases q. The mirror convention gives left and right the same
# q for mirror-image poses, and mirrored servos turn mirrored, so one table serves both.
PULSE_DIRECTION = np.array([1.0, 1.0, 1.0])
_HALF_SPAN = (PULSE_MAX_US - PULSE_NEUTRAL_US) * RAD_PER_US
# JOINT_LIMITS[j] = (lo, hi) rad: the angles reached at 900 and 2100 us.
JOINT_LIMITS = np.stack([NEUTRAL_ANGLE - _HALF_SPAN, NEUTRAL_ANGLE + _HALF_SPAN], axis=-1)
JOINT_LIMITS_18 = np.tile(JOINT_LIMITS, (6, 1))  # leg-major, index 3*i + j
JOINT_NAMES = ("coxa", "femur", "tibia")
# The bounds within_limits compares against with its default tolerance, computed once
# (the IK checks them for every point it solves).
_LIM_LO, _LIM_HI = JOINT_LIMITS[:, 0] - 1e-9, JOINT_LIMITS[:, 1] + 1e-9


def angle_to_pulse_us(q, joint):
    """Servo pulse width (us) for joint angle q (rad) of joint index 0..2 (broadcasts)."""
    j = np.asarray(joint)
    q = np.asarray(q, dtype=float)
    return PULSE_NEUTRAL_US + (q - NEUTRAL_ANGLE[j]) / (PULSE_DIRECTION[j] * RAD_PER_US)


def pulse_us_to_angle(us, joint):
    """Joint angle (rad) of joint index 0..2 for a servo pulse width in us (broadcasts)."""
    j = np.asarray(joint)
    us = np.asarray(us, dtype=float)
    return NEUTRAL_ANGLE[j] + PULSE_DIRECTION[j] * RAD_PER_US * (us - PULSE_NEUTRAL_US)


def angles_to_pulses_us(q18):
    """(..., 18) joint angles -> (..., 18) pulse widths, leg-major 3*i + j."""
    return angle_to_pulse_us(q18, np.arange(18) % 3)


def pulses_us_to_angles(us18):
    """(..., 18) pulse widths -> (..., 18) joint angles."""
    return pulse_us_to_angle(us18, np.arange(18) % 3)


def within_limits(q, tol: float = 1e-9):
    """Boolean (...,): every joint of q (..., 3) or (..., 18) inside JOINT_LIMITS."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1] == 3 and tol == 1e-9:
        return ((q >= _LIM_LO) & (q <= _LIM_HI)).all(axis=-1)
    lim = JOINT_LIMITS if q.shape[-1] == 3 else JOINT_LIMITS_18
    return np.all((q >= lim[:, 0] - tol) & (q <= lim[:, 1] + tol), axis=-1)
