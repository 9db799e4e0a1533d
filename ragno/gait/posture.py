"""Posture, the paper's second loop: leveling on the inclinometer, body height (heading: `heading`).

Leveling: the inclinometer reads the body's tilt against gravity; the correction rate is
proportional to it (with the foot-plane integration in `ragno.gait.terrain` that makes
an I-controller: no steady tilt on a constant slope). The heading hold on the gyro is
`ragno.gait.heading`.
"""

from __future__ import annotations

import numpy as np

from ragno.gait.floats import clip
from ragno.robot.kinematics import rpy_matrix_one


class Leveler:
    """The inclinometer, filtered: the body's measured tilt against gravity."""

    def __init__(self, tau: float = 0.2):
        self.tilt = np.zeros(2)  # (roll, pitch)
        self.tau = tau
        self.have_imu = False
        self._rot_key: bytes | None = None  # the tilt `rot_lb` was made from
        self._rot: np.ndarray | None = None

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
        """3x3 level (gravity-aligned) <- body, from the measured tilt. Read-only (made
        once per tilt: the tick asks for it several times)."""
        key = self.tilt.tobytes()
        if key != self._rot_key:
            rot = rpy_matrix_one(*self.tilt.tolist(), 0.0)
            rot.setflags(write=False)
            self._rot, self._rot_key = rot, key
        return self._rot


class HeightRamp:
    """Body height moving to its goal at a limited rate, with a soft start and stop."""

    def __init__(self, height: float, rate: float = 0.03):
        self.h = height
        self.v = 0.0
        self.rate = rate

    def update(self, dt: float, goal: float) -> float:
        err = goal - self.h
        want = float(clip(4.0 * err, -self.rate, self.rate))  # slows near the goal
        acc = 4.0 * self.rate  # reaches full rate in 0.25 s
        self.v += float(clip(want - self.v, -acc * dt, acc * dt))
        step = self.v * dt
        if abs(step) > abs(err):
            step, self.v = err, 0.0
        self.h += step
        return self.h
