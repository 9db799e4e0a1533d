"""Terrain and attitude through the feet: where each stance foot stands, and the body on top.

All in the body frame. Each foot has its ground offset dz from the nominal ground plane
z = ground_z (the body height): a swing foot that lands early on its switch keeps the
height it landed at (a step, a ramp); one that reaches its planned ground without
contact feels its way down (a lower step, a hole). The plane dz = a + b x + c y through
the stance feet is the support surface under the body:

* its offset `a` goes into the body height (the body climbs with the terrain);
* its tilt (b, c) is the body's attitude against the ground: with leveling on it is
  driven by the inclinometer until the platform is level (turning the body by minus
  its tilt is the same as moving the feet on that plane: z += -pitch x + roll y);
  with leveling off it decays to zero, and the body lies parallel to its support;
* swing feet aim at the plane (the ground they will most likely meet).

One representation of the attitude (foot heights), so the leveling cannot drift against
the terrain memory.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.linalg import _linalg, _umath_linalg

from ragno.gait.floats import clip

N_LEGS = 6
DZ_RATE = 0.03  # m/s the body follows the terrain under its feet at
DZ_MAX = 0.04  # m, largest terrain offset a swing aims at
SEARCH_RATE = 0.05  # m/s a foot that found no ground is lowered at
SEARCH_FREE = 0.025  # m it is lowered with the body walking on; deeper the body waits
SEARCH_MAX = 0.10  # m it is lowered at most, the body lowering for it (`ragno.gait.descent`)
CLIMB_TILT_RATE = 0.15  # rad/s: the walk-plane pitch changes no faster while climbing


def _lstsq(feet: np.ndarray, dz: np.ndarray, idx: list[int]) -> np.ndarray:
    """np.linalg.lstsq(rows [1, x, y] of feet[idx], dz[idx], rcond=None)'s solution: its
    very LAPACK call (the same bits) without its wrapper's checks and conversions, which
    cost more than the solve of a few rows (the terrain's every tick)."""
    rows, heights = feet.tolist(), dz.tolist()
    a = np.array([(1.0, rows[i][0], rows[i][1]) for i in idx])
    b = np.array([(heights[i],) for i in idx])
    rcond = _EPS * max(3, len(idx))  # lstsq's default
    with np.errstate(
        call=_linalg._raise_linalgerror_lstsq,
        invalid="call",
        over="ignore",
        divide="ignore",
        under="ignore",
    ):
        x, _, _, _ = _umath_linalg.lstsq(a, b, rcond, signature="ddd->ddid")
    return x.reshape(3)


_EPS = float(np.finfo(float).eps)


class Terrain:
    def __init__(self):
        self.dz = np.zeros(N_LEGS)
        self.searching = np.zeros(N_LEGS, dtype=bool)
        self.exhausted = np.zeros(N_LEGS, dtype=bool)  # searched SEARCH_MAX, no ground
        self.void = np.zeros(N_LEGS, dtype=bool)  # in stance over no ground (`ragno.gait.holes`)
        self._search0 = np.zeros(N_LEGS)
        self.plane = np.zeros(3)  # (a, b, c) of the last fit

    def set_offsets(self, dz) -> None:
        self.dz = np.array(dz, dtype=float)
        self.searching[:] = False
        self.void[:] = False

    def landed(self, i: int, dz: float, early: bool, contact: bool | None) -> None:
        """Leg i touched down with offset dz; without contact it feels down."""
        self.dz[i] = dz
        self.searching[i] = not early and contact is False
        self._search0[i] = dz

    def start_search(self, i: int) -> None:
        """Leg i, down on its planned ground, found none (read late): it feels down."""
        self.searching[i] = True
        self._search0[i] = self.dz[i]

    def depth(self, i: int) -> float:
        """m leg i has searched below where it was expected."""
        return float(self._search0[i] - self.dz[i])

    def give_up(self, i: int) -> None:
        """Leg i reaches no lower: no ground within its range."""
        self.searching[i] = False
        self.exhausted[i] = True

    def fit(self, feet: np.ndarray, stance: np.ndarray) -> np.ndarray:
        """(a, b, c) of dz = a + b x + c y through the stance feet (zeros if < 3)."""
        idx = [i for i, on in enumerate(stance.tolist()) if on]
        if len(idx) >= 3:
            self.plane = _lstsq(feet, self.dz, idx)
        return self.plane

    def predict(self, xy) -> float:
        a, b, c = self.plane.tolist()  # floats: numpy's scalar operations, the same bits
        # min/max, not np.clip: the same value, without its overhead on a scalar
        return float(min(max(a + b * xy[0] + c * xy[1], -DZ_MAX), DZ_MAX))

    def update(
        self,
        dt: float,
        feet: np.ndarray,
        stance: np.ndarray,
        contacts,
        tilt_rate: tuple[float, float] | None,
        gain: float,
        max_slope: float,
        search_dt: float | None = None,
        tilt_goal: float | None = None,
        hold=None,
    ) -> tuple[float, float, float]:
        """One tick: feel down, then body height and attitude from the support plane.

        tilt_rate: (d pitch, d roll) correction rates from the leveler, or None (decay).
        search_dt: how far the switch readings advanced (default dt): a foot feels down
        by the time it was read without ground, not by the gait's clock.
        tilt_goal: climbing (`ragno.gait.walkplane`), the attitude is not leveled but
        follows the plane of the stance feet, pitched `tilt_goal` (b) against it.
        hold: (6,) bool, searching feet that wait this tick (the body moves for them).
        Returns the (da, db, dc) the offsets moved by (footholds move with them).
        """
        if contacts is not None:
            self.searching &= stance & ~np.asarray(contacts, bool)
            for i in np.flatnonzero(self.searching) if np.count_nonzero(self.searching) else ():
                if hold is not None and hold[i]:
                    continue
                self.dz[i] -= SEARCH_RATE * (dt if search_dt is None else search_dt)
                if self._search0[i] - self.dz[i] >= SEARCH_MAX:
                    self.searching[i] = False
                    self.exhausted[i] = True
        else:
            self.searching[:] = False
        # a foot that found no ground bears nothing: not the support (one still feeling
        # for it is, as on flat ground a touchdown is often read a tick before its contact)
        support = stance & ~self.exhausted & ~self.void
        if np.count_nonzero(support) < 3:
            return 0.0, 0.0, 0.0
        a, b, c = self.fit(feet, support)
        da = -float(clip(a, -DZ_RATE * dt, DZ_RATE * dt))
        if tilt_goal is not None:
            k = min(1.0, gain * dt)
            lim = CLIMB_TILT_RATE * dt
            db = float(clip(-k * (b - tilt_goal), -lim, lim))
            dc = float(clip(-k * c, -lim, lim))
        elif tilt_rate is not None:
            db, dc = -tilt_rate[0] * dt, tilt_rate[1] * dt
        else:
            k = min(1.0, gain * dt)
            db, dc = -k * b, -k * c
        lim = math.tan(max_slope)
        db = float(clip(b + db, -lim, lim) - b)
        dc = float(clip(c + dc, -lim, lim) - c)
        # dz += da + db x + dc y and the plane moved, in floats (numpy's order, the same bits)
        self.dz[:] = [
            z + ((da + db * x) + dc * y)
            for z, (x, y, _) in zip(self.dz.tolist(), feet.tolist(), strict=True)
        ]
        pa, pb, pc = self.plane.tolist()
        self.plane = np.array([pa + da, pb + db, pc + dc])
        return da, db, dc
