"""Heading hold on the gyro: yaw integrated minus a bias learnt standing and walking.

The yaw-rate gyro (the paper put it on the robot for this) reads the body's turn plus a
bias. Integrated uncorrected, the sim's 0.005 rad/s bias is 3.4° in 12 s and 11.5° in
40 s, so the bias is estimated all the time, from samples forgotten over `horizon`: pairs
of the gyro's reading and the stance feet's yaw rate (`LegYawRate`, from the
potentiometers), both the body's turn. The feet read a turn ~1 % short (they slip as the
body turns), so the bias is not the mean of gyro minus feet (that would carry 1 % of the
recent turns, ±0.005 rad/s in 0.6 rad/s turns) but the offset of a line fitted through
the pairs: feet = scale × (gyro − bias), the scale's prior 1 (weight `scale_prior`), so
turns tell the scale and the straight stretches and standstills the bias.

* walking, each pair weighs `walk_weight` (1/20): the feet also carry a small systematic
  turn of their own on some gaits (up to 0.002 rad/s on a slanted ripple);
* standing, the pairs of one standstill count as one sample of weight 1 per reading:
  the gyro's mean and the feet's mean turn over the standstill. The feet's rate of one
  tick scatters by ~0.02 rad/s (pots differentiated over 20 ms), but its mean over a
  standstill of T seconds only by the readings at its ends (~0.0005 rad/s / T), while a
  settling body still turns by ~0.0015 rad/s; so the feet's mean enters scaled by
  T² / (T² + `settle_time`²): a standstill of a few ticks is taken as still (the gyro
  alone, as a walk commanded from the first tick has), one of a second or more has its
  settling turn taken out.

While stepping a reference integrates the commanded yaw rate; the difference between it
and the gyro's yaw feeds back (proportional and integral) as a small extra yaw rate, so
slip and the gait's own asymmetries do not turn a straight walk into an arc.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait.floats import array_sum, clip, column_mean


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class LegYawRate:
    """The body's yaw rate from the measured stance feet between two readings (rad/s)."""

    def __init__(self):
        self._prev: list | None = None  # the last reading's feet (x, y) and stance
        self._prev_stance: list | None = None

    def update(self, dt: float, feet_b: np.ndarray | None, stance) -> float | None:
        """feet_b: measured feet (6, 3), body frame (None: no reading); stance (6,) bool.
        None when fewer than three feet stood at both readings."""
        if feet_b is None:
            self._prev = None
            return None
        # in floats: numpy's operations in its order (floats.array_sum, column_mean)
        now, down = feet_b[:, :2].tolist(), np.asarray(stance, dtype=bool).tolist()
        prev, prev_stance = self._prev, self._prev_stance
        self._prev, self._prev_stance = now, down
        if prev is None or dt <= 0:
            return None
        both = [i for i, (d, p) in enumerate(zip(down, prev_stance, strict=True)) if d and p]
        if len(both) < 3:
            return None
        a, b = [prev[i] for i in both], [now[i] for i in both]
        ma, mb = (column_mean(a, 0), column_mean(a, 1)), (column_mean(b, 0), column_mean(b, 1))
        a = [(x - ma[0], y - ma[1]) for x, y in a]
        b = [(x - mb[0], y - mb[1]) for x, y in b]
        # the feet's rotation in the body frame (2-D Kabsch); the body turned the other way
        pairs = list(zip(a, b, strict=True))
        cross = array_sum([ax * by - ay * bx for (ax, ay), (bx, by) in pairs])
        dot = array_sum([v for (ax, ay), (bx, by) in pairs for v in (ax * bx, ay * by)])
        rot = math.atan2(cross, dot)
        return -rot / dt


class BiasFit:
    """The gyro's bias as the offset of feet = scale × (gyro − bias), least squares over
    weighted pairs forgotten over `horizon`, the scale's prior 1 (see the module doc)."""

    def __init__(self, horizon: float, scale_prior: float, settle_time: float):
        self.horizon = horizon
        self.scale_prior = scale_prior
        self.settle_time = settle_time
        # (5,) sums as tuples of floats (elementwise as numpy would, the same bits)
        self._sums = _ZEROS  # weight, Σw·gyro, Σw·feet, Σw·gyro², Σw·gyro·feet
        self._still = _ZEROS  # this standstill: readings, Σgyro·dt, T, Σfeet·dt, T_feet

    def walk(self, dt: float, gyro: float, feet: float, weight: float) -> None:
        self._fold()
        keep = math.exp(-dt / self.horizon)
        self._sums = tuple(
            keep * s + weight * p for s, p in zip(self._sums, _pair(gyro, feet), strict=True)
        )

    def stand(self, dt: float, gyro: float, feet: float | None) -> None:
        keep = math.exp(-dt / self.horizon)
        self._sums = tuple(s * keep for s in self._sums)
        seen = 0.0 if feet is None else 1.0
        new = (1.0, gyro * dt, dt, (feet or 0.0) * dt, seen * dt)
        self._still = tuple(keep * s + v for s, v in zip(self._still, new, strict=True))

    def bias(self) -> float | None:
        """None until a sample came."""
        w, g, f, gg, gf = _add(self._sums, self._standstill())
        if w <= 0:
            return None
        # minimise Σ w (feet − scale·gyro − offset)² + prior (scale − 1)²; bias = −offset/scale
        det = w * (gg + self.scale_prior) - g * g
        # clipped: feet that disagree with the gyro this much (a pot broken, the robot
        # carried) must not divide the offset by a scale near zero
        scale = float(clip((w * (gf + self.scale_prior) - g * f) / det, 0.5, 2.0))
        offset = (f - scale * g) / w
        return -offset / scale

    def _standstill(self) -> tuple:
        n, g_dt, t, f_dt, t_f = self._still
        if n <= 0 or t <= 0:
            return _ZEROS
        # the feet's mean turn, trusted as the standstill grows (module doc)
        feet = 0.0 if t_f <= 0 else f_dt / t_f * (t_f * t_f / (t_f * t_f + self.settle_time**2))
        return tuple(n * p for p in _pair(g_dt / t, feet))

    def _fold(self) -> None:
        """A standstill ended: its one sample joins the others."""
        if self._still[0] > 0:
            self._sums = _add(self._sums, self._standstill())
            self._still = _ZEROS


_ZEROS = (0.0,) * 5


def _add(a: tuple, b: tuple) -> tuple:
    return tuple(x + y for x, y in zip(a, b, strict=True))


def _pair(gyro: float, feet: float) -> tuple:
    return (1.0, gyro, feet, gyro * gyro, gyro * feet)


class HeadingHold:
    """Yaw from the integrated gyro, its bias, and the yaw-rate correction that holds the
    heading (see the module doc)."""

    def __init__(
        self,
        max_rate: float = 0.3,
        max_error: float = 0.6,
        horizon: float = 60.0,
        walk_weight: float = 0.05,
        scale_prior: float = 1.0,
        settle_time: float = 0.33,
    ):
        self.yaw = 0.0
        self.ref = 0.0
        self.bias = 0.0
        self.max_rate = max_rate
        self.max_error = max_error
        self.walk_weight = walk_weight
        self.fit = BiasFit(horizon, scale_prior, settle_time)
        self.integral = 0.0  # rad s: the heading error integrated while stepping
        self.have_gyro = False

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
            learnt = True
            if not stepping:
                self.fit.stand(g_dt, gyro_z, leg_rate)
            elif leg_rate is not None:
                self.fit.walk(g_dt, gyro_z, leg_rate, self.walk_weight)
            else:
                learnt = False
            bias = self.fit.bias() if learnt else None
            if bias is not None:
                self.bias = bias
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


__all__ = ["BiasFit", "HeadingHold", "LegYawRate"]
