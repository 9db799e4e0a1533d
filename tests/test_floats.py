"""ragno.gait.floats (and the float paths beside it) give numpy's bits on scalars."""

from __future__ import annotations

import itertools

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
