"""Legs + gyro + visual odometry fused into one planar pose: a complementary filter whose
slow part is the legs' scale (and, optionally, the gyro's residual bias) from the camera.

Measured on a walk (docs/odometry.md): the leg odometry's error from one camera frame to
the next is small and *slowly varying* (the feet slip or sink by a fraction of each
stride, so the distance comes out a few per cent short or long), the integrated gyro's is
a slowly varying bias; the camera's error per frame is several times larger but
*unbiased* (white). So the fast part of the pose comes from the legs and the gyro, and the
camera calibrates their slow errors: the legs' scale is the camera's distance along the
legs' steps over the legs' distance, both summed over the last metres walked; the gyro's
residual bias (gyro turn minus VO turn over the frame time, off by default) a scalar Kalman
filter with a random-walk model. The corrected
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
OUTLIER_SIGMAS, OUTLIER_REL = 4.0, 0.3  # a camera step farther from the legs' is a failure
# The legs' scale is the camera's distance over the legs' along their steps, summed over
# the last SCALE_WINDOW_M walked (a ratio of sums, forgotten with the distance): a single
# frame's ratio is skewed (on a curving walk its median is 4 % below the ratio of the
# sums), so a per-frame filter settles off the sums' value however it is tuned.
SCALE_WINDOW_M = 5.0
SCALE_PRIOR_M = 0.3  # the prior (scale 1) weighs as much as this distance walked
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


@dataclass
class RatioOfSums:
    """A ratio num/den of sums, older terms forgotten as `den` grows by `window`."""

    num: float
    den: float
    window: float

    @property
    def value(self) -> float:
        return self.num / self.den

    def update(self, num: float, den: float) -> None:
        keep = math.exp(-den / self.window)
        self.num = keep * self.num + num
        self.den = keep * self.den + den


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
        self.scale = RatioOfSums(SCALE_PRIOR_M, SCALE_PRIOR_M, SCALE_WINDOW_M)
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
            along = (vo.dx * legs[0] + vo.dy * legs[1]) / length
            # A frame's ratio scatters by ~20 % (the camera's 2-3 mm on a 15 mm step):
            # cutting it at fixed limits would cut one tail more than the other and bias
            # the sum, so only a step off by more than its noise allows is left out.
            miss = abs(along - self.scale.value * length)
            if miss <= OUTLIER_SIGMAS * vo.sigma_xy + OUTLIER_REL * length:
                self.scale.update(along, length)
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
