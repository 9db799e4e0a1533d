"""numpy's scalar operations the gait does every tick, in Python floats: the same bits,
without numpy's overhead on a 0-d value (microseconds a call, tens of calls a tick)."""

from __future__ import annotations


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
