"""Heading hold on the gyro: yaw integrated minus a bias learnt standing and walking.

The yaw-rate gyro (the paper put it on the robot for this) reads the body's turn plus a
bias. Integrated uncorrected, the sim's 0.005 rad/s bias is 3.4° in 12 s and 11.5° in
40 s, so the bias is estimated all the time, as a running mean (forgotten over
`horizon`) of two kinds of sample:

* standing still the body does not turn, so the gyro reads its bias: weight 1;
* walking, the stance feet's measured motion (`LegYawRate`, from the potentiometers)
  gives the body's yaw rate too, so gyro minus that rate is the bias plus the feet's
  slip: weight `walk_weight` (1/20), since slip is systematic on some gaits (up to
  0.002 rad/s on a slanted ripple). A walk commanded from the first tick, which never
  stood, learns its bias from these alone; after a standstill they only refine it.

While stepping a reference integrates the commanded yaw rate; the difference between it
and the gyro's yaw feeds back (proportional and integral) as a small extra yaw rate, so
slip and the gait's own asymmetries do not turn a straight walk into an arc.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait.floats import clip


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class LegYawRate:
    """The body's yaw rate from the measured stance feet between two readings (rad/s)."""

    def __init__(self):
        self._prev: np.ndarray | None = None
        self._prev_stance: np.ndarray | None = None

    def update(self, dt: float, feet_b: np.ndarray | None, stance) -> float | None:
        """feet_b: measured feet (6, 3), body frame (None: no reading); stance (6,) bool.
        None when fewer than three feet stood at both readings."""
        if feet_b is None:
            self._prev = None
            return None
        stance = np.asarray(stance, dtype=bool)
        prev, prev_stance = self._prev, self._prev_stance
        self._prev, self._prev_stance = feet_b[:, :2].copy(), stance.copy()
        if prev is None or dt <= 0:
            return None
        both = stance & prev_stance
        if both.sum() < 3:
            return None
        a, b = prev[both], feet_b[both, :2]
        a = a - a.mean(axis=0)
        b = b - b.mean(axis=0)
        # the feet's rotation in the body frame (2-D Kabsch); the body turned the other way
        rot = math.atan2(float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])), float(np.sum(a * b)))
        return -rot / dt


class HeadingHold:
    """Yaw from the integrated gyro, its bias, and the yaw-rate correction that holds the
    heading (see the module doc)."""

    def __init__(
        self,
        max_rate: float = 0.3,
        max_error: float = 0.6,
        horizon: float = 60.0,
        walk_weight: float = 0.05,
    ):
        self.yaw = 0.0
        self.ref = 0.0
        self.bias = 0.0
        self.max_rate = max_rate
        self.max_error = max_error
        self.horizon = horizon
        self.walk_weight = walk_weight
        self._sum = 0.0  # the bias's running mean: weighted sum of its samples ...
        self._weight = 0.0  # ... and of their weights, both forgotten over `horizon`
        self.integral = 0.0  # rad s: the heading error integrated while stepping
        self.have_gyro = False

    def _learn(self, dt: float, sample: float, weight: float) -> None:
        keep = math.exp(-dt / self.horizon)
        self._sum = keep * self._sum + weight * sample
        self._weight = keep * self._weight + weight
        self.bias = self._sum / self._weight

    def update(
        self,
        dt: float,
        gyro_z: float | None,
        wz_cmd: float,
        stepping: bool,
        enabled: bool,
        gain: float,
        leg_rate: float | None = None,
        gyro_dt: float | None = None,
    ) -> float:
        """The yaw-rate correction, rad/s. leg_rate: the stance feet's yaw rate (None:
        not known this tick); gyro_dt: the robot time gyro_z is the mean over (None: dt;
        in real time several readings, or none: 0)."""
        if gyro_z is None:
            return 0.0
        g_dt = dt if gyro_dt is None else gyro_dt
        if gyro_dt is None or gyro_dt > 0:  # no reading since the last tick: nothing new
            if not stepping:
                self._learn(g_dt, gyro_z, 1.0)
            elif leg_rate is not None:
                self._learn(g_dt, gyro_z - leg_rate, self.walk_weight)
        self.have_gyro = True
        self.yaw = _wrap(self.yaw + (gyro_z - self.bias) * g_dt)
        if not (stepping and enabled):
            self.ref, self.integral = self.yaw, 0.0
            return 0.0
        self.ref = _wrap(self.ref + wz_cmd * dt)
        err = _wrap(self.ref - self.yaw)
        if abs(err) > self.max_error:  # pushed or turned by hand: adopt the new heading
            self.ref, err, self.integral = self.yaw, 0.0, 0.0
        # PI: a gait turns the body by itself at a steady rate (its feet slip alike every
        # cycle), which a proportional term alone leaves as a steady error of rate/gain;
        # ki = gain^2 / 4 damps the loop critically
        ki = 0.25 * gain * gain
        if ki > 0:
            lim = 0.5 * self.max_rate / ki
            self.integral = float(clip(self.integral + err * dt, -lim, lim))
        return float(clip(gain * err + ki * self.integral, -self.max_rate, self.max_rate))


__all__ = ["HeadingHold", "LegYawRate"]
