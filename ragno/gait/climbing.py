"""The gait engine's climbing: a front leg that meets an edge hands over to the climb sequence.

A mixin of `GaitEngine` (it works on the engine's feet, scheduler, terrain and posture):

* a front swing leg held back by something (its measured foot off the command) or whose
  switch closes above the ground it aims at has met an edge: `_climbs_over` starts the
  climb sequence (`ragno.gait.climbseq`), and `_climb_tick` runs it in place of the gait
  until it is over (the gait then takes the posture as at a start);
* going down, a foot that finds no ground feels for it by the stance search
  (`ragno.gait.terrain`).
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait import guard, walkplane
from ragno.gait.climbseq import ClimbSequence
from ragno.gait.tick import Tick
from ragno.msgs import LegMode
from ragno.robot import stability

FRONT_LEGS = (0, 3)  # lf, rf: the legs that find an edge and start the climb sequence
BUMP_FROM = 0.2  # swing progress from which a closed switch before mid-swing is an edge
OVER_REMAINING = 0.2  # s a probing swing is kept from its touchdown while it times itself
EDGE_MIN = 0.015  # m: a switch closing this far above the ground aimed at is an edge
# m a swing foot (measured) is held off its last command: the leg (the tibia, often: it
# leads the foot) is stopped by an edge. Landing, the command is nearly still; mid-swing
# the servos lag it by up to ~10 mm in lockstep, more in real time.
OBSTRUCTED_LANDING, OBSTRUCTED = 0.015, 0.03


class ClimbingMixin:
    """Methods of GaitEngine; see the module doc."""

    # ------------------------------------------------------------------ helpers
    def _dz_point(self, p) -> np.ndarray:
        """A body-frame point as (x, y, terrain offset)."""
        return np.array([p[0], p[1], p[2] - self.ground_z()])

    def _body_point(self, q) -> np.ndarray:
        return np.array([q[0], q[1], q[2] + self.ground_z()])

    def _reaches(self, i: int, pts) -> bool:
        """Leg i reaches every point (x, y, dz) with the body as it is."""
        feet = np.repeat(self.feet[None], len(pts), axis=0)
        for k, q in enumerate(pts):
            feet[k, i] = self._body_point(q)
        return bool(guard.reachable(feet)[:, i].all())

    # ------------------------------------------------------------------ the sequence
    def _climbs_over(self, i: int, up: bool, t: float) -> bool:
        """A front leg found an edge (stopped on its way up: `up`; no ground where it
        landed): the climb sequence starts (True). Other legs: False."""
        if i not in FRONT_LEGS or self.seq is not None:
            return False
        ground = ~self.sched.swing.copy()
        ground[i] = False
        if self.terrain.searching.any():
            ground &= ~self.terrain.searching
        # the body's pitch over the ground its feet stand on (the plane through them:
        # steadier than the inclinometer while a leg is being stopped)
        f = self.feet[ground]
        slope = np.polyfit(f[:, 0], f[:, 2], 1)[0] if np.ptp(f[:, 0]) > 0.05 else 0.0
        pitch_up = -math.atan(float(slope))
        self.seq = ClimbSequence(
            self.feet,
            ground,
            i,
            up,
            None if self._meas is None else self._meas[i],
            pitch_up=pitch_up,
            back_to=self.lift_from[i],
            knee_b=None if self._meas_q is None else stability.leg_points(self._meas_q)[i, 2],
        )
        self.seq.budget = self.plan_budget
        return True

    def _climb_tick(self, t: float, dt: float, sn, contacts, blocked, events: list[str]) -> Tick:
        """A tick of the climb sequence: its feet, IK; the gait walks on once it is over."""
        seq = self.seq
        feet, swinging, armed = seq.tick(dt, contacts, self._meas)
        events += seq.events
        seq.events = []
        self.feet = feet
        self.sched.swing[:] = swinging
        self.q = self._ik(feet)
        self._remember_command(t)
        com_l, rot_lb = self._com_level(), self.level.rot_lb
        modes = [
            LegMode.LEG_MODE_RELEASE
            if blocked[i]
            else LegMode.LEG_MODE_SWING
            if armed[i]
            else LegMode.LEG_MODE_STANCE
            for i in range(len(feet))
        ]
        tick = Tick(
            t=t,
            q=self.q.copy(),
            modes=modes,
            swing=swinging.copy(),
            phase=np.zeros(len(feet)),
            event_in=np.zeros(len(feet)),
            margin=guard.margin(feet, ~swinging, com_l, rot_lb),
            transitioning=False,
            clamp_reason=f"climbing: {seq.state}",
            gait=self.sched.pattern,
            feet=feet.copy(),
            twist=np.zeros(3),
            mode="climbing",
            events=events,
            strategy="",
        )
        if seq.finished and sn.joints is not None:
            self.seq = None
            self.reset(sn.joints, t, contacts)
            tick.events.append("walking on from the climb")
        return tick

    # ------------------------------------------------------------------ events
    def _remember_command(self, t: float) -> None:
        """The feet commanded at t, kept to judge later measurements by (`_measure`)."""
        self._sent.append((t, self.feet.copy()))

    def _commanded(self, plan_t: float | None) -> np.ndarray:
        """The feet commanded at plan_t (None: the last command sent)."""
        if plan_t is not None:
            for t, feet in reversed(self._sent):
                if t <= plan_t + 1e-6:
                    return feet
        return self.feet

    def _measure(self, sn) -> None:
        """The feet the pots read and how far each is off the command the robot was
        executing then (xy): in real time the state arrives a pipeline late, so against
        the present command a swing foot on open ground would lag by its speed times
        that delay, and read as stopped by an edge."""
        self._meas_q = sn.joints
        if sn.joints is None or self.feet is None:
            self._meas = None
            self._lag[:] = 0.0
            return
        self._meas = sn.feet_body()
        ref = self._commanded(sn.plan_t)
        self._lag = np.hypot(*(self._meas[:, :2] - ref[:, :2]).T)

    def _obstructed(self, i: int, landing: bool) -> bool:
        """Front swing leg i is held back by something (the measured foot off its
        command). The legs behind do not look for edges: the climb sequence the front
        legs start steps them over (a lag of theirs on even ground is no edge)."""
        if i not in FRONT_LEGS:
            return False
        return bool(self._lag[i] > (OBSTRUCTED_LANDING if landing else OBSTRUCTED))

    def _ground_at(self, xy) -> float:
        """The ground offset a swing aims at, at xy: the support plane, or a foothold
        found there (`Footholds.expected`)."""
        plane = self.terrain.predict(xy)
        return self.holds.expected(xy, plane, self._uneven) if self.s.climb else plane

    def _above_ground(self, i: int) -> bool:
        """Swing foot i's switch closed with the foot (measured) above the ground it aims
        at by more than EDGE_MIN: the face or the corner of an edge, not ground."""
        if i not in FRONT_LEGS:
            return False
        foot = self.feet[i] if self._meas is None else self._meas[i]
        return foot[2] - self.ground_z() > self._ground_at(self.aep[i, :2]) + EDGE_MIN

    def _bump(self, i: int, t: float) -> list[str]:
        """Front swing leg i met an edge on its way: the climb sequence starts."""
        self._climbs_over(i, up=True, t=t)
        return []

    def _climb_update(self, dt: float) -> None:
        """Whether the stance feet stand on more than one plane (footholds tell the ground)."""
        stance = ~self.sched.swing
        self._uneven = walkplane.uneven(self.terrain.dz, self.feet, stance, self.terrain.plane)
