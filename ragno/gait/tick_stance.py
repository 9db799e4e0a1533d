"""The gait tick's touchdowns and stance (step 3 of `ragno.gait.engine`).

Swings due to land or landed early on their switch, the body twist slowed as the
governor says, the stance feet carried by it."""

from __future__ import annotations

import math

import numpy as np

from ragno.gait import guard
from ragno.gait.climbing import BUMP_FROM, OVER_REMAINING
from ragno.gait.floats import mask_legs
from ragno.gait.holes import Probe
from ragno.gait.tick import Sensors
from ragno.gait.trajectory import carry
from ragno.robot.geometry import LEG_NAMES

STOP_LANDING = 0.2  # s: a swing foot is put down within this after a stop
EARLY_CONTACT = 0.5  # swing progress after which a closed foot switch is touchdown


class StanceMixin:
    """Methods of GaitEngine; see the module doc."""

    def _planned_touchdowns(self, t: float, dt: float, aep, dz_ground: float, contacts) -> None:
        """Swing legs due land. Without a reading of the switch at its touchdown yet, a leg
        feels for the ground only once one says there is none (a late reading is no hole)."""
        behind = self.readings.behind(t)
        for i in self.over:  # these time their own swings
            self.sched.hold_swing(i, t, 0.5, OVER_REMAINING)
        for i in self.sched.due_touchdowns(t):
            if self.s.climb and self._obstructed(i, landing=True):
                self._events += self._bump(i, t)
                continue
            self._swing(i, 1.0, aep, dt, dz_ground)  # the last bit of the swing
            if behind:
                self._touchdown(i, t, early=False, contact=None)
                self.readings.await_reading(i, t)
            else:
                contact = None if contacts is None else bool(contacts[i])
                self._touchdown(i, t, early=False, contact=contact)
        for i in self.readings.no_ground_found(self.sched.swing, contacts):
            self.terrain.start_search(i)

    def _early_touchdowns(self, t: float, sn: Sensors, contacts, blocked) -> list[str]:
        """A swing foot whose switch closes (or whose leg the reflex blocks) in the second
        half of its swing has landed."""
        if not self.s.contact_touchdown or (contacts is None and sn.blocked is None):
            return []
        sched, events = self.sched, []
        hit = blocked | (contacts if contacts is not None else False)
        new_hit, self._prev_hit = hit & ~self._prev_hit, hit.copy()
        t_read = self.readings.time(t)
        for i in mask_legs(sched.swing & ~hit & ~self.landing & self.s.climb):
            if i not in self.over and sched.progress(i, t_read) >= BUMP_FROM:
                if self._obstructed(i, landing=False):
                    events += self._bump(i, t)  # something stops the leg on its way
        for i in mask_legs(sched.swing & hit):
            if isinstance(self.over.get(i), Probe):
                events += self._probe_contact(i, t)
                continue
            if i in self.over:
                events += self._over_contact(i, t, sn, blocked, bool(new_hit[i]))
                continue
            # the swing's progress when the switch was read: a closure read late
            # is judged where the foot was, not where the plan has got to since
            u = sched.progress(i, t_read)
            if t_read < sched.t_lift[i]:
                continue
            if u < EARLY_CONTACT:
                continue  # a scrape: a blocked leg is released (see _tick)
            if self.s.climb and not self.landing[i] and self._above_ground(i):
                if new_hit[i]:
                    events += self._bump(i, t)  # a face or a corner, not ground
                continue
            if blocked[i] and sn.joints is not None:
                # The reflex froze the leg where it met the ground: go on from where
                # the foot really is, not where the plan had got to.
                self.feet[i] = sn.feet_body()[i]
                events.append(f"{LEG_NAMES[i]} blocked at u={u:.2f}: touchdown")
            self._touchdown(i, t, early=True, contact=True)
        return events

    def _land_swings(self, t: float) -> None:
        """Halted: every swing foot is put down within STOP_LANDING (a step-over feels
        down where it is)."""
        for so in self.over.values():
            so.phase = "descend"
        for i in np.flatnonzero(self.sched.swing & ~self.landing):
            if i in self.over:
                continue
            self.sched.cut_swing(i, t, STOP_LANDING)
            self.landing[i] = True

    def _carry_stance(self, dt: float, sn: Sensors, contacts, still: bool, com_l, rot_lb):
        """The body twist (with the heading hold), slowed as the governor says; the
        stance feet carried by it."""
        sched, s = self.sched, self.s
        feet_meas = None if sn.joints is None else sn.feet_body()
        down = ~sched.swing if contacts is None else ~sched.swing & contacts
        # the robot time the readings span: the tick's in lockstep, in real time that of
        # the readings since the last tick (missed ticks add theirs; none came: 0)
        span = dt if sn.gyro_dt is None else sn.gyro_dt
        leg_rate = self.leg_yaw.update(span, feet_meas, down)
        # heading hold only while walking somewhere: stepping home it would turn the body
        wz_corr = self.heading.update(
            dt,
            sn.gyro_z,
            float(self.v_state[2]),
            sched.stepping and not still,
            s.heading_hold,
            s.heading_gain,
            leg_rate,
            gyro_dt=sn.gyro_dt,
        )
        twist = self.v_state + np.array([0.0, 0.0, wz_corr])
        stance = ~sched.swing
        self.v_exec = self._speed_scale(twist, stance, dt, com_l, rot_lb) * twist
        if self.s.climb:
            self.holds.carry(self.v_exec, dt)
        self.voids.carry(self.v_exec, dt)
        # the stance feet carried (each point by itself: carrying all six gives these
        # their bits) and put on their ground, in one write
        gz, moved = self.ground_z(), carry(self.feet, self.v_exec, dt).tolist()
        rows = zip(
            stance.tolist(), moved, self.feet.tolist(), self.terrain.dz.tolist(), strict=True
        )
        self.feet[:] = [(x, y, gz + dz) if on else old for on, (x, y, _), old, dz in rows]

    def _speed_scale(self, twist, stance, dt: float, com_l, rot_lb) -> float:
        """The governor's body speed scale (its reason in `_slow_reason`), no more than the
        cap of any leg lifted over a narrow support."""
        sched = self.sched
        phi, period = sched.phi, sched.period
        # s to each leg's liftoff (inf: none planned), in floats
        to_lift = [
            (v - phi) * period if math.isfinite(v) else math.inf for v in sched.next_lift.tolist()
        ]
        g, self._slow_reason = guard.governor(
            self.feet, stance, twist, to_lift, dt, com_l, rot_lb, self.s.lift_margin
        )
        caps = self.cap.tolist()
        cap = min([1.0] + [caps[i] for i, sw in enumerate(sched.swing.tolist()) if sw])
        if cap < g:
            g, self._slow_reason = cap, "slowing: a leg swings over a narrow support"
        deep = self._searching_deep()
        if deep:
            g, self._slow_reason = 0.0, deep
        return g

    def _touchdown(self, i: int, t: float, early: bool, contact: bool | None) -> None:
        self.sched.touchdown(i, t)
        dz = self.feet[i, 2] - self.ground_z()
        self.terrain.landed(i, dz, early, contact)
        if contact is not False:
            self.holds.add(self.feet[i, :2], dz)
        self.over.pop(i, None)
        self.landing[i] = False
        self.cap[i] = 1.0
