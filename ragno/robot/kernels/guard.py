"""The stability guard's look-ahead, compiled: `ragno.gait.guard.governor`'s bits.

Each stance foot carried by the body twist to its liftoff and whether its leg reaches it
there, every foot carried over the look-ahead."""

from __future__ import annotations

import numpy as np

from ragno.robot.kernels.jit import _c, _jit
from ragno.robot.kernels.legs import _ik_foot
from ragno.robot.kernels.stride import _carry_xy


@_jit
def _carry_reach(feet, tw, tau, ta, es, ik):  # pragma: no cover - compiled
    """guard.governor's look-ahead at one twist tw (3,): each foot of feet (6, 3) carried
    over its own tau (6,) and whether its leg reaches it there (IK within the limits),
    and every foot carried over ta: (reachable (6,) bool, carried (6, 3))."""
    vx, vy, wz = tw[0], tw[1], tw[2]
    ok = np.empty(6, np.bool_)
    ahead = np.empty((6, 3))
    p = np.empty(3)
    for i in range(6):
        p[0], p[1] = _carry_xy(feet[i, 0], feet[i, 1], vx, vy, wz, tau[i])
        p[2] = feet[i, 2]
        ok[i] = _ik_foot(p, i, es, True, ik)[3] == 0
        ahead[i, 0], ahead[i, 1] = _carry_xy(feet[i, 0], feet[i, 1], vx, vy, wz, ta)
        ahead[i, 2] = feet[i, 2]
    return ok, ahead


def carry_reach(feet: np.ndarray, tw, tau, ta: float, es: float, ik: tuple):
    """`_carry_reach` (arrays made contiguous, the figures floats)."""
    return _carry_reach(_c(feet), _c(tw), _c(tau), float(ta), float(es), ik)
