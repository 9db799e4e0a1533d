"""A foot that finds no ground within its search feels for it back towards where it came from.

A mixin of `GaitEngine` (climbing off; the climb sequence has its own going down). A
swing that lands without contact searches down in stance (`ragno.gait.terrain`); when
that search is exhausted the foot hangs over a hole, supports nothing and would be
carried on into the hole's far wall. Instead the leg is lifted at once and probes: up
out of the hole, PROBE_STEP back along the way its swing came (the ground it lifted from
is known to be there), down again, and so on PROBE_TRIES times, the body waiting. A
probe that finds ground is a touchdown; the gait goes on from it (the next swing starts
short of the hole and lands past it). When no probe finds ground within reach the leg
says so, stands where it is and counts for nothing until its next swing.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait import guard
from ragno.gait.foothold import StepOver
from ragno.gait.terrain import SEARCH_FREE
from ragno.robot.geometry import LEG_NAMES

PROBE_STEP = 0.02  # m back along the swing's way per probe
PROBE_TRIES = 3  # probes before the leg gives up
PROBE_DEPTH = SEARCH_FREE  # m below the expected ground a probe feels before the next one
PROBE_SWING = 0.4  # s the scheduler is told a probe lasts (it times itself)
# m a probe clears the ground it moves back over (known ground: less than a step-over's),
# and m/s it comes down at (the switch stops it; ground is expected a few mm below)
PROBE_CLEARANCE, PROBE_DESCEND = 0.008, 0.12


class Probe(StepOver):
    """One leg's probing swing: rise, cross to the probe point, descend (`StepOver`'s
    phases, terrain offsets in the body frame); `back_dir` points where ground was."""

    def __init__(self, start, target, back_dir):
        apex = max(start[2], target[2]) + PROBE_CLEARANCE
        super().__init__(start, target, apex, bumped=False)
        self.back_dir = np.asarray(back_dir, dtype=float)
        self.tries = 1

    def step(self, dt: float, ready: bool) -> np.ndarray:
        if self.phase != "descend":
            return super().step(dt, ready)
        self.p[2] -= PROBE_DESCEND * dt
        return self.p.copy()


class HolesMixin:
    """Methods of GaitEngine; see the module doc."""

    def _probe_holes(self, t: float, com_l, rot_lb) -> list[str]:
        """Stance legs whose search found no ground start probing (one leg at a time),
        each once the other legs on the ground hold the body by the lift margin without
        it (until then it hangs, out of the support plane, and waits)."""
        events = []
        for i in np.flatnonzero(self.terrain.exhausted & ~self.sched.swing):
            if self.over or self.terrain.void[i]:
                self.terrain.exhausted[i] = False
                continue
            others = ~self.sched.swing & self._bearing() & (np.arange(len(self.feet)) != i)
            if guard.margin(self.feet, others, com_l, rot_lb) < self.s.lift_margin:
                continue
            self.terrain.exhausted[i] = False
            depth = self.terrain.depth(i)
            here = self._dz_point(self.feet[i])
            d = self.lift_from[i, :2] - here[:2]
            n = math.hypot(*d)
            back = d / n if n > 1e-6 else np.array([-1.0, 0.0])
            self.over[i] = Probe(here, self._probe_point(here[:2] + PROBE_STEP * back), back)
            self.sched.lift_now(i, t, PROBE_SWING)
            self.cap[i] = 0.0  # the body waits for the foot
            events.append(
                f"{LEG_NAMES[i]}: no ground within {1000 * depth:.0f} mm:"
                f" feeling for it {1000 * PROBE_STEP:.0f} mm back"
            )
        return events

    def _probe_point(self, xy) -> np.ndarray:
        return np.array([xy[0], xy[1], self.terrain.predict(xy)])

    def _probe_step(self, i: int, dt: float) -> None:
        """Advance leg i's probe; deep enough without ground (or out of reach): the next."""
        so = self.over[i]
        prev = so.p.copy()
        p = so.step(dt, True)
        if not self._reaches(i, [p]):
            so.p[:] = prev
            if so.phase == "descend":
                self._probe_further(i, so)
            else:  # it cannot get there: down from where it is
                so.target[:2] = so.p[:2]
                so.phase = "descend"
        elif so.phase == "descend" and so.p[2] < so.target[2] - PROBE_DEPTH:
            self._probe_further(i, so)
        self.feet[i] = self._body_point(so.p)

    def _probe_further(self, i: int, so: Probe) -> None:
        if so.tries >= PROBE_TRIES:
            self._events.append(
                f"{LEG_NAMES[i]}: no ground within reach {1000 * PROBE_STEP * so.tries:.0f} mm"
                " back: it stands in the air, bearing nothing, until its next step"
            )
            self.over.pop(i)
            self.sched.touchdown(i, self.t_prev)
            self.terrain.void[i] = True
            self.terrain.dz[i] = so.p[2]
            self.cap[i] = 1.0
            return
        so.tries += 1
        so.target = self._probe_point(so.target[:2] + PROBE_STEP * so.back_dir)
        so.apex = max(so.p[2], so.target[2]) + PROBE_CLEARANCE
        so.back = so.p[:2].copy()
        so.phase = "rise"

    def _probe_contact(self, i: int, t: float) -> list[str]:
        """The switch of a probing leg closed: ground, if it was coming down."""
        so = self.over[i]
        if so.phase != "descend":
            return []  # the hole's wall, on the way up or across
        self._touchdown(i, t, early=True, contact=True)
        return [f"{LEG_NAMES[i]} found ground {1000 * PROBE_STEP * so.tries:.0f} mm back"]
