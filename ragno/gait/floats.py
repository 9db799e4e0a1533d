"""numpy's scalar operations the gait does every tick, in Python floats: the same bits,
without numpy's overhead on a 0-d value (microseconds a call, tens of calls a tick); the
legs of a (6,) mask as a list; the values that surely round to a given one."""

from __future__ import annotations

import math

import numpy as np

_PAIRWISE_MAX = 128  # numpy sums longer runs by halves (not repeated here)


def clip(x: float, lo: float, hi: float) -> float:
    """np.clip(x, lo, hi) of floats, as numpy forms it: x kept unless it is beyond a
    bound (so on a tie, a zero's sign is x's), a NaN (x or a bound) passed on."""
    if lo != lo or hi != hi:
        return lo + hi
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


def array_sum(values: list[float]) -> float:
    """np.sum of a short float64 array (values in memory order), as numpy adds: under 8
    one by one from 0.0, from 8 on in eight running sums (its pairwise sum's block)."""
    n = len(values)
    if n < 8:
        total = 0.0
        for v in values:
            total += v
        return total
    if n > _PAIRWISE_MAX:
        return float(np.sum(np.array(values, dtype=float)))
    r = list(values[:8])
    i = 8
    while i < n - n % 8:
        r = [r[j] + values[i + j] for j in range(8)]
        i += 8
    total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for v in values[i:]:
        total += v
    return total


def column_mean(rows: list, j: int) -> float:
    """np.mean(a, axis=0)[j] of a short (k, m) float64 array as rows: numpy adds the
    rows one by one, then divides by k."""
    total = rows[0][j]
    for r in rows[1:]:
        total += r[j]
    return total / len(rows)


_TENS = tuple(10.0**k for k in range(8))
_TIE = 0.4999  # a scaled value this far from an integer or more is near a tie


def round_to(x: float, decimals: int) -> float:
    """round(x, decimals) of a float (decimals 0..7): Python's correctly rounded result,
    several times faster. Away from a tie the decimal integer n nearest to x * 10**d
    is that of its float product, and the float nearest n / 10**d is the IEEE quotient
    (both exact); near a tie, and beyond 2**50, Python's own rounding decides."""
    scale = _TENS[decimals]
    y = x * scale
    n = math.floor(y + 0.5) if -1e15 < y < 1e15 else None
    if n is None or not -_TIE < y - n < _TIE:
        return round(x, decimals)
    return math.copysign(n / scale, x)


def mask_legs(mask: np.ndarray) -> list[int]:
    """np.flatnonzero of a (6,) bool array, as a list (a third of its cost)."""
    return [i for i, on in enumerate(mask.tolist()) if on]


def mask_any(mask: np.ndarray) -> bool:
    """mask.any() of a (6,) bool array (a third of its cost)."""
    return True in mask.tolist()


def rounding_cell(r: float, half: float) -> tuple[float, float]:
    """The open interval of values that surely round to r on a grid of step 2 * half
    (round half to even or correctly rounded decimals alike): a little less than half
    a step either side, the side of its sign only for a zero (rounding keeps the sign),
    empty for a value not finite."""
    inner = half * (1.0 - 2e-4)
    if not math.isfinite(r):
        return math.inf, -math.inf
    if r != 0.0:
        return r - inner, r + inner
    return (0.0, inner) if math.copysign(1.0, r) > 0 else (-inner, -0.0)
