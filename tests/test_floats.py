"""ragno.gait.floats (and the float paths beside it) give numpy's bits on scalars."""

from __future__ import annotations

import itertools
import math

import numpy as np

from ragno.gait.floats import clip
from ragno.gait.trajectory import _ease_float, ease

SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, np.nan, np.inf, -np.inf, 1e-300, -2.0, 2.0]


def _bits(v: float) -> int:
    return int(np.float64(v).view(np.int64))


def _same(a: float, b: float) -> bool:
    return (a != a and b != b) or _bits(a) == _bits(b)


def test_clip_is_numpys_on_zeros_infinities_nans_and_crossed_bounds():
    for x, lo, hi in itertools.product(SPECIAL, repeat=3):
        assert _same(clip(x, lo, hi), float(np.clip(x, lo, hi))), (x, lo, hi)


def test_clip_is_numpys_on_random_floats():
    rng = np.random.default_rng(4)
    for x, lo, hi in rng.normal(0, 1, (20000, 3)):
        assert _bits(clip(x, lo, hi)) == _bits(float(np.clip(x, lo, hi)))


def test_ease_of_a_float_is_numpys():
    rng = np.random.default_rng(5)
    for u in [*SPECIAL, *rng.uniform(-0.5, 1.5, 20000)]:
        assert _same(_ease_float(float(u)), float(ease(u)))


def test_carry_legs_is_carry_point_by_point():
    from ragno.gait.trajectory import carry, carry_legs
    from ragno.robot.geometry import neutral_stance

    rng = np.random.default_rng(6)
    for k in range(500):
        feet = neutral_stance() + rng.normal(0, 0.02, (6, 3))
        twist = rng.normal(0, 0.2, 3)
        twist[2] = (0.0, 1e-12, twist[2])[k % 3]  # straight, the small-angle branch, turning
        taus = rng.uniform(0.0, 0.14, 6)
        ref = carry(feet, twist[None, None, :], taus[None, :])
        got = carry_legs(feet, twist, taus)[None]
        assert ref.shape == got.shape and np.array_equal(ref.view(np.int64), got.view(np.int64))
        # one twist, one tau (the engine's every tick: the float path) against broadcasting
        one = carry(feet, twist, float(taus[0]))
        wide = carry(feet[None], twist[None, None, :], np.full((1, 1), taus[0]))[0]
        assert np.array_equal(one.view(np.int64), wide.view(np.int64))


def test_array_sum_and_column_mean_add_as_numpy_does():
    from ragno.gait.floats import array_sum, column_mean

    rng = np.random.default_rng(7)
    for n in [*range(1, 40), 127, 128, 129, 300]:
        for _ in range(200 if n < 40 else 5):
            v = rng.normal(0, 1, n) * 10.0 ** rng.integers(-8, 8, n)
            assert _bits(array_sum(v.tolist())) == _bits(float(np.sum(v))), n
    for k in range(1, 9):
        for _ in range(500):
            a = rng.normal(0, 0.1, (k, 2)) + rng.normal(0, 1, 2)
            ref = a.mean(axis=0)
            assert [_bits(column_mean(a.tolist(), j)) for j in (0, 1)] == [_bits(v) for v in ref]


def test_leg_yaw_rate_in_floats_is_the_numpy_formula():
    from ragno.gait.heading import LegYawRate

    def reference(prev, now, both, dt):
        a, b = prev[both], now[both]
        a, b = a - a.mean(axis=0), b - b.mean(axis=0)
        num = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
        return -math.atan2(num, float(np.sum(a * b))) / dt

    rng = np.random.default_rng(8)
    for _ in range(3000):
        legs = LegYawRate()
        f0 = rng.normal(0, 0.1, (6, 3))
        f1 = f0 + rng.normal(0, 0.002, (6, 3))
        s0, s1 = rng.random(6) < 0.8, rng.random(6) < 0.8
        assert legs.update(0.02, f0, s0) is None
        got = legs.update(0.02, f1, s1)
        both = s0 & s1
        if both.sum() < 3:
            assert got is None
        else:
            assert _bits(got) == _bits(reference(f0[:, :2], f1[:, :2], both, 0.02))


def test_the_limiters_key_and_the_tilt_grid_round_as_numpy_does():
    from ragno.gait.stride import _round5
    from ragno.gait.tick_command import TILT_STEPS, _tilt_step

    rng = np.random.default_rng(9)
    xs = [*SPECIAL, *rng.normal(0, 0.3, 20000), *np.round(rng.normal(0, 0.3, 5000), 5)]
    xs += [2.5e-6, -2.5e-6, 0.5e-5, -0.5e-5, 1.5e-5]
    for x in xs:
        assert _same(_round5(float(x)), float(np.round(x, 5))), x
        ref = float(np.round(np.degrees(x) * TILT_STEPS) / TILT_STEPS)
        assert _same(_tilt_step(float(x)), ref), x
