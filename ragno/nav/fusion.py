"""Legs + gyro + visual odometry fused into one planar pose: a complementary filter whose
slow part is two Kalman-estimated biases.

Measured on a walk (docs/odometry.md): the leg odometry's error from one camera frame to
the next is small and *slowly varying* (the feet slip or sink by a fraction of each
stride, so the distance comes out a few per cent short or long), the integrated gyro's is
a slowly varying bias; the camera's error per frame is several times larger but
*unbiased* (white). So the fast part of the pose comes from the legs and the gyro, and the
camera calibrates their slow errors: each frame it measures the legs' scale (VO distance
over legs distance along the step) and the gyro's residual bias (gyro turn minus VO turn
over the frame time), each a scalar Kalman filter with a random-walk model. The corrected
legs' step and the camera's step are then averaged by their variances (the Kalman update
of one increment measured twice). A frame without a VO fit keeps the corrected legs' step,
so losing the camera costs only the calibration's freshness.

Inputs are increments between consecutive camera frames, each in the earlier body frame:
`legs` from state/odometry (legs, gyro yaw), `vo` a `ragno.nav.vo.Increment` or None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ragno.nav.vo import Increment

LEG_SIGMA_REL = 0.01  # 1-sigma of a leg step's length once its scale is corrected, relative
LEG_SIGMA_ABS = 0.0003  # m, per frame (pot quantisation)
GYRO_SIGMA = 0.0003  # rad per frame, the integrated gyro's noise (measured on walks: 0.015 deg)
MIN_STEP_FOR_SCALE = 0.003  # m: shorter leg steps say nothing about the scale
SCALE_LIMITS = (0.7, 1.3)  # a scale outside this is a failure, not slip
SCALE_PRIOR_SIGMA = 0.05
SCALE_WALK = 0.002  # per frame: how fast the scale may change (ground changes)
BIAS_PRIOR_SIGMA = 0.01  # rad/s
BIAS_WALK = 0.00005  # rad/s per frame: a gyro bias drifts slowly (temperature)


@dataclass
class Scalar:
    """A scalar Kalman filter with a random-walk model."""

    value: float
    var: float
    walk_var: float

    def update(self, z: float, r: float) -> None:
        self.var += self.walk_var
        k = self.var / (self.var + r)
        self.value += k * (z - self.value)
        self.var *= 1.0 - k


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def compose(pose: np.ndarray, inc) -> np.ndarray:
    """pose (x, y, yaw) moved by an increment (dx, dy, dyaw) in its own frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x = pose[0] + c * inc[0] - s * inc[1]
    y = pose[1] + s * inc[0] + c * inc[1]
    return np.array([x, y, wrap(pose[2] + inc[2])])


def between(a, b) -> np.ndarray:
    """The increment from pose a to pose b, in a's frame."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap(b[2] - a[2])])


class PoseFusion:
    """The fused pose, moved on once per camera frame (`step`)."""

    def __init__(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, learn_bias: bool = False):
        self.pose = np.array([x, y, yaw], dtype=float)
        # Off by default: on the sim's checkered floor the camera's own yaw is biased
        # (-0.01 deg a frame, docs/odometry.md), more than the gyro once the gait's heading
        # hold has learnt its bias at a standstill; learning from it made the heading worse.
        self.learn_bias = learn_bias
        self.scale = Scalar(1.0, SCALE_PRIOR_SIGMA**2, SCALE_WALK**2)
        self.bias = Scalar(0.0, BIAS_PRIOR_SIGMA**2, BIAS_WALK**2)
        self.frames = 0
        self.vo_used = 0

    def step(self, dt: float, legs, vo: Increment | None) -> np.ndarray:
        """Move on by one frame: `legs` (dx, dy, dyaw) since the last frame, over dt s."""
        legs = np.asarray(legs, dtype=float)
        self.frames += 1
        if vo is not None and dt > 0:
            self._calibrate(dt, legs, vo)
        s = self.scale.value
        step = np.array([s * legs[0], s * legs[1], legs[2] - self.bias.value * dt])
        if vo is not None:
            step = self._average(step, vo)
            self.vo_used += 1
        self.pose = compose(self.pose, step)
        return self.pose

    def _calibrate(self, dt: float, legs: np.ndarray, vo: Increment) -> None:
        length = math.hypot(legs[0], legs[1])
        if length >= MIN_STEP_FOR_SCALE:
            along = (vo.dx * legs[0] + vo.dy * legs[1]) / length**2
            if SCALE_LIMITS[0] < along < SCALE_LIMITS[1]:
                self.scale.update(along, (vo.sigma_xy / length) ** 2)
        if not self.learn_bias:
            return
        gyro_bias = (legs[2] - vo.dyaw) / dt
        self.bias.update(gyro_bias, (math.hypot(vo.sigma_yaw, GYRO_SIGMA) / dt) ** 2)

    def _average(self, legs: np.ndarray, vo: Increment) -> np.ndarray:
        leg_xy = LEG_SIGMA_REL * math.hypot(legs[0], legs[1]) + LEG_SIGMA_ABS
        w_xy = leg_xy**2 / (leg_xy**2 + vo.sigma_xy**2)
        w_yaw = GYRO_SIGMA**2 / (GYRO_SIGMA**2 + vo.sigma_yaw**2)
        return np.array(
            [
                legs[0] + w_xy * (vo.dx - legs[0]),
                legs[1] + w_xy * (vo.dy - legs[1]),
                legs[2] + w_yaw * wrap(vo.dyaw - legs[2]),
            ]
        )
