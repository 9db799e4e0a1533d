"""The gait tick's liftoffs and swings (steps 4 and 5 of `ragno.gait.engine`), and the IK.

Due legs lift if the stability guard allows it, feet found off neutral at start are
re-placed one at a time, swing feet are blended towards their touchdown points."""

from __future__ import annotations

import numpy as np

from ragno.gait import guard
from ragno.gait.holes import Probe
from ragno.gait.patterns import N_LEGS
from ragno.gait.trajectory import lift_float, swing_fraction
from ragno.robot import kinematics
from ragno.robot.geometry import LEG_NAMES

SWING_SPEED_MAX = 0.6  # m/s, horizontal: a safety net, the limiter keeps well below
IK_PULL_STEPS = 12  # bisection steps pulling an unreachable foot towards neutral


class SwingMixin:
    """Methods of GaitEngine; see the module doc."""

    def _liftoffs(self, t: float, still: bool, home, com_l, rot_lb, resting: bool) -> list[str]:
        """Due legs lift if the stability guard allows it, at full or reduced body speed;
        standing still, a leg already home skips its step."""
        sched, events = self.sched, []
        if self.over:
            return events  # one leg over an edge at a time, the others on the ground
        bearing = self._bearing()  # the feet do not change while the due legs are looked at
        for i in sched.due_liftoffs():
            if still and home[i]:
                sched.skip(i, t)
                continue
            duration = max(
                (sched.planned_td[i] - sched.phi) * sched.period, sched.min_swing * sched.swing_time
            )
            scale = guard.lift_scale(
                i,
                self.feet,
                sched.swing,
                sched.pattern.max_swing,
                self.v_exec,
                duration,
                com_l,
                rot_lb,
                self.s.lift_margin,
                resting,
                bearing,
            )
            if scale is None:
                continue
            if scale < 1.0:
                events.append(f"{LEG_NAMES[i]} lifts with the body slowed to {scale:g}")
            sched.liftoff(i, t)
            self._begin_swing(i, scale)
        return events

    def _begin_swing(self, i: int, cap: float) -> None:
        """Leg i has lifted: its swing starts from where the foot is; `cap` is the body
        speed scale while it is in the air."""
        self.base[i] = self.feet[i]
        self.lift_from[i] = self.feet[i]
        self.terrain.void[i] = False
        if self._uneven:
            self.holds.add(self.feet[i, :2], self.feet[i, 2] - self.ground_z())
        self.u_prev[i] = 0.0
        self.lift_h[i] = self.lift_for(i)
        self.landing[i] = False
        self.cap[i] = cap

    def _replace_feet(self, t: float, settled: bool, com_l, rot_lb, resting: bool) -> list[str]:
        """Recovery: one leg at a time, the farthest from its neutral point whose lift
        the other five support by the lift margin, steps to its neutral point."""
        sched = self.sched
        if sched.swing.any() or not settled:
            return []
        if not self.to_place:
            self.recovering = False
            return ["feet re-placed: walking from here"]
        dur = sched.swing_time
        pick = None
        bearing = self._bearing()
        for i in self.to_place:
            scale = guard.lift_scale(
                i,
                self.feet,
                sched.swing,
                1,
                np.zeros(3),
                dur,
                com_l,
                rot_lb,
                self.s.lift_margin,
                resting,
                bearing,
            )
            if scale is not None:
                pick = i
                break
        if pick is None:
            # no lift keeps the lift margin: the one that keeps the most, if any
            m = [
                guard.margin(self.feet, ~sched.swing & (np.arange(N_LEGS) != i), com_l, rot_lb)
                for i in self.to_place
            ]
            k = int(np.argmax(m))
            if m[k] <= 0.0:
                self.to_place.clear()
                self.recovering = False
                return ["no leg can be re-placed statically: walking from here"]
            pick = self.to_place[k]
        self.to_place.remove(pick)
        sched.lift_now(pick, t, dur)
        self._begin_swing(pick, 1.0)
        return [f"{LEG_NAMES[pick]} re-placed"]

    def _swing(self, i: int, u: float, aep: np.ndarray, dt: float, dz_ground: float) -> None:
        """Move swing foot i to progress u: blend its ground point towards the target,
        add the lift (a leg stepping over an edge: `_step_over`)."""
        if isinstance(self.over.get(i), Probe):
            self._probe_step(i, dt)
            return
        if i in self.over:
            self._step_over(i, dt)
            return
        # in floats: the numpy path's operations on the foot's three coordinates
        landing, (bx, by, bz) = bool(self.landing[i]), self.base[i].tolist()
        if landing:
            tx, ty, tz = bx, by, self.ground_z() + 0.0
        else:
            tx, ty, _ = aep[i].tolist()
            tz = self.ground_z() + self._ground_at(aep[i, :2].copy())
        frac = swing_fraction(float(self.u_prev[i]), u)
        nx, ny, nz = bx + (tx - bx) * frac, by + (ty - by) * frac, bz + (tz - bz) * frac
        dx, dy = nx - bx, ny - by  # a far-moved target must not whip the foot
        if not dx * dx + dy * dy <= (0.999 * SWING_SPEED_MAX * dt) ** 2:
            reach = float(np.hypot(dx, dy))  # np.hypot's bits near the limit
            if reach > SWING_SPEED_MAX * dt:
                k = SWING_SPEED_MAX * dt / reach
                nx, ny = bx + dx * k, by + dy * k
        if landing:
            nz += dz_ground
        self.base[i] = nx, ny, nz
        self.u_prev[i] = u
        self.feet[i] = nx, ny, nz + self.lift_h[i] * lift_float(u)

    def _ik(self, feet: np.ndarray) -> np.ndarray:
        q, ok = kinematics.joints_from_feet_body(feet, raise_on_error=False)
        if False not in ok.tolist():
            return q
        # Out of reach (a transient the limiter did not foresee): pull the foot towards
        # its neutral point just enough; failing that, the leg keeps its last angles.
        n = self.neutral_points()
        q = q.reshape(6, 3)
        for i in np.flatnonzero(~ok):
            lo, hi = 0.0, 1.0
            for _ in range(IK_PULL_STEPS):
                mid = 0.5 * (lo + hi)
                p = n.copy()
                p[i] = n[i] + mid * (feet[i] - n[i])
                lo, hi = (mid, hi) if guard.reachable(p)[i] else (lo, mid)
            p = n.copy()
            p[i] = n[i] + lo * (feet[i] - n[i])
            qi, oki = kinematics.joints_from_feet_body(p, raise_on_error=False)
            q[i] = qi.reshape(6, 3)[i] if oki[i] else self.q.reshape(6, 3)[i]
        return q.reshape(18)
