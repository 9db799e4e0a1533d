"""Uneven ground: the stance feet no longer on one plane (a step under some of them).

Where they are not, a plane through them says little of any one place, and a swing aims
at the nearest foothold a foot found there instead (`ragno.gait.foothold.Footholds`).
"""

from __future__ import annotations

import numpy as np

PLANAR_TOL = 0.01  # m: stance feet this close to their plane stand on even ground


def uneven(dz: np.ndarray, feet: np.ndarray, stance: np.ndarray, plane) -> bool:
    """The stance feet's terrain offsets are off their fitted plane by more than PLANAR_TOL."""
    if stance.sum() < 4:
        return False
    a, b, c = plane
    res = dz[stance] - (a + b * feet[stance, 0] + c * feet[stance, 1])
    return bool(np.abs(res).max() > PLANAR_TOL)
