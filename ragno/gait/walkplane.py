"""The climbing posture: the body raised and pitched for a leg to reach, on the walk plane.

On even ground the body stands at its height, leveled on the inclinometer (or parallel to
its support). Climbing — a leg stepping over an edge or feeling down for ground, or the
stance feet no longer on one plane (`uneven`) — the body's attitude follows the walk
plane, the plane through the stance feet (as OpenSHC/Syropod's rough-terrain mode does),
with the offsets the reach model asked for: raised by `dz` and pitched `b_goal` against
that plane (`ragno.robot.reach.posture_for`), so the stepping leg reaches its apex while
every stance foot stays in reach. Once the ground under the feet is even again and no leg
has climbed for `SETTLE`, the body returns to its height and to leveling.
"""

from __future__ import annotations

import numpy as np

PLANAR_TOL = 0.01  # m: stance feet this close to their plane stand on even ground
SETTLE = 1.0  # s of even ground without a climbing leg before the body relaxes
DZ_MAX = 0.04  # m the body is raised at most for a climb (and lowered, for a descent)


class ClimbPosture:
    def __init__(self):
        self.dz = 0.0  # m, added to the body height goal
        self.b_goal: float | None = None  # pitch against the walk plane (None: leveling)
        self.quiet = 0.0

    @property
    def climbing(self) -> bool:
        return self.b_goal is not None

    def want(self, dz: float, b_goal: float) -> None:
        """A leg needs the body dz off its height and pitched b_goal on the walk plane."""
        self.dz = float(np.clip(dz, -DZ_MAX, DZ_MAX))
        self.b_goal = float(b_goal)
        self.quiet = 0.0

    def update(self, dt: float, busy: bool, uneven: bool) -> None:
        """busy: a leg is stepping over or feeling down; uneven: the stance feet are not on
        one plane. Even and idle for SETTLE: back to the standing posture."""
        if not self.climbing:
            return
        if busy or uneven:
            self.quiet = 0.0
            return
        self.quiet += dt
        if self.quiet >= SETTLE:
            self.dz, self.b_goal = 0.0, None


def uneven(dz: np.ndarray, feet: np.ndarray, stance: np.ndarray, plane) -> bool:
    """The stance feet's terrain offsets are off their fitted plane by more than PLANAR_TOL."""
    if stance.sum() < 4:
        return False
    a, b, c = plane
    res = dz[stance] - (a + b * feet[stance, 0] + c * feet[stance, 1])
    return bool(np.abs(res).max() > PLANAR_TOL)
