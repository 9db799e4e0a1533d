"""The gait engine's climbing: a front leg that meets an edge hands over to the climb sequence.

A mixin of `GaitEngine` (it works on the engine's feet, scheduler, terrain and posture):

* a front swing leg held back by something (its measured foot off the command) or whose
  switch closes above the ground it aims at has met an edge: `_climbs_over` starts the
  climb sequence (`ragno.gait.climbseq`), and `_climb_tick` runs it in place of the gait
  until it is over (the gait then takes the posture as at a start);
* older pieces (`StepOver`, feeling down in the air, `ClimbPosture` on the walk plane) are
  reached only from `_bump` when no sequence can start; going down is the stance search's.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait import edges, guard, walkplane
from ragno.gait import stepplan as sp
from ragno.gait.climbseq import ClimbSequence
from ragno.gait.foothold import CLEARANCE, StepOver
from ragno.gait.tick import Tick
from ragno.msgs import LegMode
from ragno.robot import kinematics, reach
from ragno.robot.geometry import LEG_NAMES

FRONT_LEGS = (0, 3)  # lf, rf: the legs that find an edge and start the climb sequence
BUMP_FROM = 0.2  # swing progress from which a closed switch before mid-swing is an edge
CLIMB_GUESS = 0.04  # m above where a foot met an edge its top is looked for (each time)
APEX_STEP = 0.005  # m: the apex search's resolution
SEARCH_FREE = 0.025  # m a foot feels down with the body still walking; deeper it waits
DEEPER = 0.02  # m a foot at its reach asks the posture for, to feel further down
ASK_EVERY = 0.5  # s between a waiting foot's requests to the posture
OVER_REMAINING = 0.2  # s a step-over is kept from its touchdown while it times itself
STEP_MIN = 0.015  # m: a foothold this far above or below the lift point is stepped over
EDGE_MIN = 0.015  # m: a switch closing this far above the ground aimed at is an edge
STEP_BEYOND = 0.04  # m past where an edge stopped a foot it is put down, on the top
# m a swing foot (measured) is held off its last command: the leg (the tibia, often: it
# leads the foot) is stopped by an edge. Landing, the command is nearly still; mid-swing
# the servos lag it by up to ~10 mm in lockstep, more in real time.
OBSTRUCTED_LANDING, OBSTRUCTED = 0.015, 0.03
COMMANDS_KEPT = 50  # ticks of commanded feet kept, to find the one a reading stands for


class ClimbingMixin:
    """Methods of GaitEngine; see the module doc."""

    # the edges the last climb crossed, carried with the body (`edges.Passed`): a fresh
    # climb near them starts from them
    passed: edges.Passed | None = None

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

    def _ask_posture(self, i: int, pts) -> bool:
        """Set the climb posture that lets leg i reach the points (x, y, dz); False if no
        body move does."""
        body = np.array([self._body_point(q) for q in pts])
        mv = reach.posture_for(self.feet, ~self.sched.swing, i, body)
        if mv is None:
            return False
        dz, dpitch = mv
        if dz or dpitch or self.climb.climbing:
            b = float(self.terrain.plane[1])
            self.climb.want(self.height.h + dz - self.s.body_height, b + dpitch)
        return True

    def _highest_apex(self, i: int, xys, lo: float, hi: float) -> float:
        """The highest dz in [lo, hi] over all xys the posture lets leg i reach (lo if
        none), bisected to APEX_STEP; the posture asked for it is set."""
        if self._ask_posture(i, [(x, y, hi) for x, y in xys]):
            return hi
        while hi - lo > APEX_STEP:
            mid = 0.5 * (lo + hi)
            if self._ask_posture(i, [(x, y, mid) for x, y in xys]):
                lo = mid
            else:
                hi = mid
        self._ask_posture(i, [(x, y, lo) for x, y in xys])
        return lo

    def _start_over(self, i: int, t: float, target, apex_hi: float, bumped: bool) -> StepOver:
        start = self._dz_point(self.feet[i])
        so = StepOver(start, target, apex_hi, bumped)
        lo = max(start[2], so.target[2]) + 0.5 * CLEARANCE
        so.apex = self._highest_apex(i, [so.back, so.target[:2]], lo, max(apex_hi, lo))
        so.origin = self._dz_point(self.lift_from[i])
        self.over[i] = so
        self.cap[i] = 0.0  # the body waits for a leg stepping over an edge
        self.sched.hold_swing(i, t, 0.5, OVER_REMAINING)
        return so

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
            passed=self.passed,
        )
        self.passed = None
        self.over.clear()
        return True

    def _climb_tick(self, t: float, dt: float, sn, contacts, blocked, events: list[str]) -> Tick:
        """A tick of the climb sequence: its feet, IK; the gait walks on once it is over."""
        seq = self.seq
        gyro = None
        if sn.gyro_z is not None:  # with the bias the heading learnt walking to the edge
            gyro = (sn.gyro_z, dt if sn.gyro_dt is None else sn.gyro_dt, self.heading.bias)
        feet, swinging, armed = seq.tick(dt, contacts, self._meas, sn.realtime, gyro)
        events += seq.events
        seq.events = []
        self.feet = feet
        self.sched.swing[:] = swinging
        self.q = self._ik(feet)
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
            self.passed = edges.Passed.of(seq.edge, lambda p: sp.to_body(p, seq.pose))
            tick.events.append("walking on from the climb")
        return tick

    # ------------------------------------------------------------------ events
    def _measure(self, sn, t: float, plan_t: float | None) -> None:
        """The feet the pots read and how far each is off the command the robot was
        executing when they were read (xy): the last one in lockstep; in real time the
        one of `plan_t` (the robot runs behind the gait by its pipeline: against the last
        command, a front foot's ordinary lag read as a leg stopped by an edge, the edge
        placed 35 mm short on the 0.06 m step)."""
        sent = self.feet
        if self.s.climb and self.feet is not None:
            if self._cmd_t is not None:
                self._cmds.append((self._cmd_t, self.feet.copy()))
            self._cmd_t = t  # this tick's command: self.feet at the next tick
            if plan_t is not None:
                sent = next((f for tc, f in reversed(self._cmds) if tc <= plan_t + 1e-6), sent)
        if sn.joints is None or self.feet is None:
            self._meas = None
            self._lag[:] = 0.0
            return
        self._meas = sn.feet_body()
        self._lag = np.hypot(*(self._meas[:, :2] - sent[:, :2]).T)

    def _obstructed(self, i: int, landing: bool) -> bool:
        """Front swing leg i is held back by something (the measured foot off its
        command). The legs behind do not look for edges: the climb sequence the front
        legs start steps them over (a lag of theirs on even ground is no edge)."""
        if i not in FRONT_LEGS:
            return False
        if self._lag[i] <= (OBSTRUCTED_LANDING if landing else OBSTRUCTED):
            return False
        if self._stepping_off(i):
            return False
        # a command out of the leg's reach is held short by the IK, not by an edge
        return bool(guard.reachable(self.feet)[i])

    def _stepping_off(self, i: int) -> bool:
        """Swing leg i lifted from ground below the feet on the ground: it steps off a top
        it is leaving (a far edge); that top's edge against its tibia, behind it, or ground
        above its aim is no edge ahead."""
        down = ~self.sched.swing
        lifted = self.lift_from[i, 2] - self.ground_z()
        return bool(down.any() and lifted < float(np.median(self.terrain.dz[down])) - STEP_MIN)

    def _ground_at(self, xy) -> float:
        """The ground offset a swing aims at, at xy: the support plane, or a foothold
        found there (`Footholds.expected`)."""
        plane = self.terrain.predict(xy)
        return self.holds.expected(xy, plane, self._uneven) if self.s.climb else plane

    def _above_ground(self, i: int) -> bool:
        """Swing foot i's switch closed with the foot (measured) above the ground it aims
        at and above where it lifted from (level), by more than EDGE_MIN: the face or the
        corner of an edge up, not ground. (Below a drop, with feet still on the top behind, the
        plane through the feet slopes down ahead of the front feet and aims them below the
        lower ground: a front foot landing level with where it lifted from there started a
        climb below the block's far edge.)"""
        if i not in FRONT_LEGS or self._stepping_off(i):
            return False
        foot = self.feet[i] if self._meas is None else self._meas[i]
        if foot[2] - self.ground_z() <= self._ground_at(self.aep[i, :2]) + EDGE_MIN:
            return False
        # its rise from where it lifted, in the level frame: the body pitched over the two
        # levels (its rear feet still up) sees level ground ahead rise towards its nose
        rise = self.level.rot_lb @ (np.asarray(foot, float) - self.lift_from[i])
        return bool(rise[2] > EDGE_MIN)

    def _bump(self, i: int, t: float) -> list[str]:
        """Swing leg i met an edge on its way: a front leg starts the climb sequence;
        another steps over it, from where the foot is."""
        if self._climbs_over(i, up=True, t=t):
            return []
        if self._meas is not None:
            self.feet[i] = self._meas[i]
        here = self._dz_point(self.feet[i])
        target = self._dz_point(self.aep[i])
        # onto the top, past the edge that stopped the foot: STEP_BEYOND on from where it
        # was stopped along its swing, at least as far as it was going
        d = target[:2] - self._dz_point(self.lift_from[i])[:2]
        n = float(np.hypot(*d))
        if n > 1e-6:
            beyond = here[:2] + STEP_BEYOND * d / n
            if np.dot(beyond - target[:2], d) > 0:
                target[:2] = beyond
        target[2] = here[2]  # the top is at least as high as where the foot met it
        so = self._start_over(i, t, target, here[2] + CLIMB_GUESS, bumped=True)
        return [
            f"{LEG_NAMES[i]} met an edge {1000 * here[2]:.0f} mm up: stepping over it"
            f" (apex {1000 * so.apex:.0f} mm)"
        ]

    def _over_contact(self, i: int, t: float, sn, blocked, new: bool) -> list[str]:
        """The switch of a leg stepping over closed: landed (coming down), or the edge
        again (going up or across: higher, if the body can give it)."""
        so = self.over[i]
        if so.phase == "descend":
            if blocked[i] and sn.joints is not None:
                self.feet[i] = kinematics.feet_body(sn.joints)[i]
            back = getattr(so, "retreating", False)
            self._touchdown(i, t, early=True, contact=True)
            if back:
                return [f"{LEG_NAMES[i]} back where it lifted from"]
            return []
        return self._over_again(i) if new else []

    def _over_again(self, i: int) -> list[str]:
        """A leg stepping over met the edge again on its way up or across: higher, from
        where the foot is, if the body can give it."""
        so = self.over[i]
        if self._meas is not None:
            so.p[:] = self._dz_point(self._meas[i])
        here = so.p
        apex = self._highest_apex(i, [here[:2], so.target[:2]], so.apex, here[2] + CLIMB_GUESS)
        so.raise_apex(apex)
        return [f"{LEG_NAMES[i]} met the edge again {1000 * here[2]:.0f} mm up"]

    def _feel_down(self, i: int, t: float, relift: bool = False) -> None:
        """Leg i found no ground where it was to land: it feels on down, in the air."""
        if relift:  # it had been put down (it searched, or a reading came late): in the air
            self.sched.lift_now(i, t, 2 * OVER_REMAINING)
            self.terrain.searching[i] = False
        here = self._dz_point(self.feet[i])
        so = StepOver(here, here, here[2], bumped=False)
        so.phase = "descend"
        so.origin = self._dz_point(self.lift_from[i])
        self.over[i] = so
        self.cap[i] = 1.0
        self.sched.hold_swing(i, t, 0.5, OVER_REMAINING)

    # ------------------------------------------------------------------ the swing
    def _step_over(self, i: int, dt: float) -> None:
        """Advance leg i's step-over (or feeling down); the foot waits where it is while
        the posture the leg needs is still coming."""
        so = self.over[i]
        if so.phase == "cross" and self._obstructed(i, landing=False):
            self._events += self._over_again(i)
        ready = so.phase == "rise" and self._reaches(i, [(*so.target[:2], so.apex)])
        prev = so.p.copy()
        p = so.step(dt, ready)
        if not self._reaches(i, [p]):
            so.p[:] = prev
            if so.phase == "descend":
                self._deeper(i, so, dt)
            else:
                so.stuck(dt)
        if so.phase == "descend" and so.p[2] < so.target[2] - SEARCH_FREE:
            self.cap[i] = 0.0  # deep: the body waits for the foot
        self.feet[i] = self._body_point(so.p)

    def _deeper(self, i: int, so: StepOver, dt: float) -> None:
        """A foot feeling down is at its reach: the body lowers (pitches) for it, or there
        is no ground within reach and the foot goes back to where it lifted from."""
        so.asked = getattr(so, "asked", ASK_EVERY) + dt
        if so.asked < ASK_EVERY:
            return
        so.asked = 0.0
        deeper = so.p.copy()
        deeper[2] -= DEEPER
        if self._ask_posture(i, [deeper]) and self.climb.dz > -walkplane.DZ_MAX + 1e-6:
            return
        if getattr(so, "retreating", False):
            return
        depth = so.target[2] - so.p[2]
        self._events.append(
            f"{LEG_NAMES[i]}: no ground within reach ({1000 * depth:.0f} mm below where"
            " it was expected): stepped back"
        )
        origin = so.origin
        so.target = origin.copy()
        so.apex = max(so.p[2], origin[2]) + CLEARANCE
        so.back = so.p[:2].copy()
        so.phase = "rise"
        so.retreating = True

    def _climb_update(self, dt: float) -> None:
        """The climb posture kept while a leg climbs or the ground under the feet is uneven."""
        if self.passed is not None:
            self.passed.carry(self.v_exec, dt)
            if self.passed.far():
                self.passed = None
        stance = ~self.sched.swing
        self._uneven = walkplane.uneven(self.terrain.dz, self.feet, stance, self.terrain.plane)
        self.climb.update(dt, bool(self.over) or bool(self._searching_deep()), self._uneven)
