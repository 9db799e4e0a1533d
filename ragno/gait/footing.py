"""Where the feet can be: the ground feet of a posture, the stance at a height, the swing apex.

All in the body frame. `ground_feet` reads which feet of a measured posture stand on the
ground (a start from any posture); `stance_at` is the neutral stance for a body height;
`max_lift` is how high each leg can lift its foot there (the femur's range caps it).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ragno.gait import guard
from ragno.gait.patterns import N_LEGS
from ragno.robot.geometry import ROBOT, neutral_stance

AIR_TOL = 0.004  # m above the plane of the lowest feet: a foot found in the air
MAX_SLOPE = 0.4  # the steepest ground plane (rise over run) a posture is read on
SINGULAR = 1e-6  # |det| under which three feet do not span a plane
LIFT_RESERVE = 0.002  # m kept below the femur's limit at the swing apex
LIFT_SEARCH_MAX = 0.08  # m: no leg lifts its foot higher than this
LIFT_SEARCH_STEPS = 16  # bisection steps (0.08 m / 2^16: about a micrometre)
LIFT_KEY_DECIMALS = 3  # body heights are looked up to the millimetre


def ground_feet(feet: np.ndarray, contacts=None, max_slope: float = MAX_SLOPE) -> np.ndarray:
    """(6,) bool: the feet (6, 3) (body frame) standing on the ground.

    The foot switches if at least three are closed; else geometry: the ground is the
    plane through three feet with no foot below it (by more than AIR_TOL) that holds
    the most feet within AIR_TOL (then the least tilted); those feet are down.
    """
    if contacts is not None and np.asarray(contacts, bool).sum() >= 3:
        return np.asarray(contacts, bool).copy()
    best, best_key = np.ones(N_LEGS, dtype=bool), None
    for tri in itertools.combinations(range(N_LEGS), 3):
        a = np.column_stack([np.ones(3), feet[tri, 0], feet[tri, 1]])
        if abs(np.linalg.det(a)) < SINGULAR:
            continue
        c0, b, c = np.linalg.solve(a, feet[tri, 2])
        if math.hypot(b, c) > max_slope:
            continue
        res = feet[:, 2] - (c0 + b * feet[:, 0] + c * feet[:, 1])
        if res.min() < -AIR_TOL:
            continue
        on = res <= AIR_TOL
        key = (int(on.sum()), -math.hypot(b, c))
        if best_key is None or key > best_key:
            best, best_key = on, key
    return best


def stance_at(h: float, lift_h: float = 0.0) -> np.ndarray:
    """(6, 3) the neutral stance with the body h above the ground (feet lifted lift_h)."""
    feet = neutral_stance()
    feet[:, 2] = -(h - ROBOT.foot_radius) + lift_h
    return feet


_MAX_LIFT: dict[float, np.ndarray] = {}


def max_lift(h: float) -> np.ndarray:
    """(6,) highest swing apex (m above its ground) each leg reaches, ground h below it.

    The femur's range caps it (about 38 mm at the standing height): a larger step_height
    is flattened to this, and said so in the clamp reason.
    """
    key = round(h, LIFT_KEY_DECIMALS)
    if key not in _MAX_LIFT:
        lo, hi = np.zeros(N_LEGS), np.full(N_LEGS, LIFT_SEARCH_MAX)
        for _ in range(LIFT_SEARCH_STEPS):
            mid = 0.5 * (lo + hi)
            feet = stance_at(key)
            feet[:, 2] += mid
            ok = guard.reachable(feet)
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        _MAX_LIFT[key] = np.maximum(0.0, lo - LIFT_RESERVE)
    return _MAX_LIFT[key]
