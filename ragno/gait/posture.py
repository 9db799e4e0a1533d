"""Posture, the paper's second loop: leveling on the inclinometer, heading on the gyro, body height.

Leveling: the inclinometer reads the body's tilt against gravity; the correction rate is
proportional to it (with the foot-plane integration in `ragno.gait.terrain` that makes
an I-controller: no steady tilt on a constant slope). Heading: yaw integrates the gyro
(minus the bias it reads while the robot stands still); while stepping, a reference
integrates the commanded yaw rate and the difference feeds back as a small extra yaw
rate, so slip does not turn a straight walk into an arc.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.robot.kinematics import rpy_matrix


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class Leveler:
    """The inclinometer, filtered: the body's measured tilt against gravity."""

    def __init__(self, tau: float = 0.2):
        self.tilt = np.zeros(2)  # (roll, pitch)
        self.tau = tau
        self.have_imu = False

    def update(self, dt: float, imu_rpy: tuple[float, float] | None) -> None:
        if imu_rpy is None:
            return
        a = min(1.0, dt / self.tau) if self.have_imu else 1.0
        self.tilt += a * (np.asarray(imu_rpy, dtype=float) - self.tilt)
        self.have_imu = True

    def rates(self, enabled: bool, gain: float) -> tuple[float, float] | None:
        """(pitch, roll) correction rates, rad/s, or None when not leveling."""
        if not (enabled and self.have_imu):
            return None
        return gain * float(self.tilt[1]), gain * float(self.tilt[0])

    @property
    def rot_lb(self) -> np.ndarray:
        """3x3 level (gravity-aligned) <- body, from the measured tilt."""
        return rpy_matrix(np.array([self.tilt[0], self.tilt[1], 0.0]))


class HeadingHold:
    """Yaw from the integrated gyro, and the yaw-rate correction that holds the heading."""

    def __init__(self, max_rate: float = 0.3, max_error: float = 0.6, bias_tau: float = 2.0):
        self.yaw = 0.0
        self.ref = 0.0
        self.bias = 0.0
        self.max_rate = max_rate
        self.max_error = max_error
        self.bias_tau = bias_tau
        self.have_gyro = False

    def update(
        self,
        dt: float,
        gyro_z: float | None,
        wz_cmd: float,
        stepping: bool,
        enabled: bool,
        gain: float,
    ) -> float:
        if gyro_z is None:
            return 0.0
        if not stepping:
            # Standing still the body does not turn: what the gyro reads is its bias
            # (a MEMS gyro drifts; uncorrected, 0.005 rad/s is 3 deg in 10 s).
            a = min(1.0, dt / self.bias_tau) if self.have_gyro else 1.0
            self.bias += a * (gyro_z - self.bias)
        self.have_gyro = True
        self.yaw = _wrap(self.yaw + (gyro_z - self.bias) * dt)
        if not (stepping and enabled):
            self.ref = self.yaw
            return 0.0
        self.ref = _wrap(self.ref + wz_cmd * dt)
        err = _wrap(self.ref - self.yaw)
        if abs(err) > self.max_error:  # pushed or turned by hand: adopt the new heading
            self.ref, err = self.yaw, 0.0
        return float(np.clip(gain * err, -self.max_rate, self.max_rate))


class HeightRamp:
    """Body height moving to its goal at a limited rate, with a soft start and stop."""

    def __init__(self, height: float, rate: float = 0.03):
        self.h = height
        self.v = 0.0
        self.rate = rate

    def update(self, dt: float, goal: float) -> float:
        err = goal - self.h
        want = float(np.clip(4.0 * err, -self.rate, self.rate))  # slows near the goal
        acc = 4.0 * self.rate  # reaches full rate in 0.25 s
        self.v += float(np.clip(want - self.v, -acc * dt, acc * dt))
        step = self.v * dt
        if abs(step) > abs(err):
            step, self.v = err, 0.0
        self.h += step
        return self.h
