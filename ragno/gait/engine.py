"""The gait engine: velocity and gait commands in, 18 joint references and leg phases out, per tick.

Pure and deterministic (time comes in with every `step`), so the service, the tests and
the benchmarks run the same code. Feet are planned in the body frame. One tick
(`GaitEngine.step`, each step a method of its own):

1. posture: inclinometer and gyro filtered, body height ramped, servo sag estimated,
   terrain and attitude updated through the stance feet (`ragno.gait.terrain`);
2. the commanded twist clamped to what the present pattern can walk (`StrideLimiter`,
   with the reason), then acceleration-limited; stepping started or stopped;
3. touchdowns (planned, or early on the foot switch), the governor (`ragno.gait.guard`),
   the stance feet carried by the body motion;
4. liftoffs, each only if the stability guard allows it — this is what keeps a gait
   switch statically stable at every tick;
5. swing feet blended towards their touchdown points, IK.

The phases live in their own modules, mixed into `GaitEngine` (as climbing, holes and
descent are): `tick_posture` (1.), `tick_command` (2.), `tick_stance` (3.), `tick_swing`
(4., 5.), `tick_output` (the `Tick`). This module: the engine's state, its configuration,
its start from a posture, the tick's order and its clock.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ragno.gait import guard
from ragno.gait.climbing import COMMANDS_KEPT, ClimbingMixin
from ragno.gait.descent import DescentMixin, Voids
from ragno.gait.floats import mask_legs
from ragno.gait.foothold import Footholds, StepOver
from ragno.gait.footing import ground_feet, max_lift, stance_at
from ragno.gait.heading import HeadingHold, LegYawRate
from ragno.gait.holes import HolesMixin
from ragno.gait.patterns import N_LEGS, GaitPattern, pattern
from ragno.gait.posture import HeightRamp, Leveler
from ragno.gait.readings import SwitchReadings
from ragno.gait.scheduler import LegScheduler
from ragno.gait.settings import ConfigError, GaitSettings
from ragno.gait.strategy import (
    ContactWatch,
    GroundWatch,
    Strategy,
    StrategyPolicy,
    base_gait,
)
from ragno.gait.stride import StrideLimit, StrideLimiter
from ragno.gait.terrain import Terrain
from ragno.gait.tick import SWING_MODE_FROM, Sensors, Tick, hold_tick
from ragno.gait.tick_command import CommandMixin, moving
from ragno.gait.tick_output import OutputMixin
from ragno.gait.tick_posture import HEIGHT_TOL, PostureMixin
from ragno.gait.tick_stance import StanceMixin
from ragno.gait.tick_swing import SwingMixin
from ragno.gait.trajectory import carry, touchdown_point
from ragno.gait.walkplane import ClimbPosture
from ragno.robot import kinematics
from ragno.robot.geometry import ROBOT, neutral_stance

ACTIONS = ("walk", "stand", "sit", "stop")
HALTING = ("stop", "sit")  # actions under which no leg lifts and the posture holds
MIN_LIFT = 0.005  # m: a body height that cannot lift a foot this high is refused
LAND_TIME = 0.25  # s a foot found in the air at start takes to come down
RECOVER_TOL = 0.005  # m: a foot this far from its neutral point at start is re-placed
START_HEIGHTS = (0.02, 0.12)  # m: the body height read from a posture at start, clipped
MAX_DT = 0.2  # s: a longer gap between the plan's ticks counts as this
# a gap between ticks of this many control periods or more is a stall (`_plan_clock`): the
# 0.2-0.6 s a starved gait loses at once. A few ticks missed in a row are real time's
# ordinary jitter, which the plan catches up on: pausing for those too (from 3 periods on)
# made a walk with half its ticks missed at random lag its own odometry (0.084 m off over
# 0.68 m walked, 0.020 m over 0.97 m without the pauses: tests/test_odometry_missed_ticks)
STALL_PERIODS = 10
PAUSES_KEPT = 16  # stalls remembered, to map the robot's command stamps onto the plan's time
BELLY_CLEARANCE = 0.003  # m: a body underside this close to the ground rests on it


class GaitEngine(
    PostureMixin,
    CommandMixin,
    StanceMixin,
    SwingMixin,
    OutputMixin,
    ClimbingMixin,
    HolesMixin,
    DescentMixin,
):
    """Tripod, ripple and wave in any direction, switched online; see the module doc.
    Climbing (edges, steps, feeling for ground): `ragno.gait.climbing`."""

    def __init__(self, settings: GaitSettings | None = None):
        self.s = settings or GaitSettings()
        self.check(self.s)
        self.limiter = self._make_limiter(self.s)
        pat = pattern(base_gait(self.s.gait))
        self.sched = LegScheduler(pat, self._duty(pat, self.s), self.s.period(pat.name))
        self.height = HeightRamp(self.s.body_height)
        self.level = Leveler()
        self.heading = HeadingHold()
        self.leg_yaw = LegYawRate()  # the stance feet's yaw rate, for the gyro's bias
        self.terrain = Terrain()
        self.feet: np.ndarray | None = None  # (6, 3) commanded, body frame
        self.sag = 0.0  # m the servos give under the weight
        self.base = np.zeros((N_LEGS, 3))  # swing: ground-level point of the path
        self.u_prev = np.zeros(N_LEGS)
        self.lift_h = np.zeros(N_LEGS)
        self.landing = np.zeros(N_LEGS, dtype=bool)
        self.cap = np.ones(N_LEGS)  # body speed scale while leg i swings
        self.v_cmd = np.zeros(3)
        self.v_state = np.zeros(3)
        self.v_exec = np.zeros(3)
        self.action = "walk"
        self.limit: StrideLimit | None = None
        self.q = kinematics.standing_joints()
        self.t_prev: float | None = None  # the plan's time of the last tick
        self._t_robot: float | None = None  # the robot's time of the last tick
        self._lost = 0.0  # s of robot time the plan stood still through (stalls)
        self._pauses: deque = deque(maxlen=PAUSES_KEPT)  # (robot t resumed, lost before, after)
        self.switches = 0
        self._pending: GaitSettings | None = None
        self._slow_reason = ""
        self.to_place: list[int] = []  # legs to re-place before walking
        self.recovering = False  # re-placing feet found off neutral
        self.policy = StrategyPolicy(self.s)  # gait strategy on reflex events
        self.watch = ContactWatch(early_from=SWING_MODE_FROM)
        self.ground = GroundWatch()  # gait auto: the body's signals of irregular ground
        self.readings = SwitchReadings()
        self.strat: Strategy = self.policy.strategy(self.s.gait, self.s.step_height)
        self._neutral_key: bytes | None = None  # neutral_points, lift_heights: cached
        self._neutral: np.ndarray | None = None
        self._lifts_key: tuple | None = None
        self._servo_lifts: dict[tuple, float] = {}  # `_servo_lift`'s answers
        self._servo_limited = False  # the step lowered by the servos' speed, not the femur
        self._lifts: tuple[float, ...] = ()
        self._spec_kept: tuple | None = None  # `_spec`'s last answer, and its cells
        self._lifts_kept: tuple | None = None  # what `lift_heights` last depended on
        self.holds = Footholds()  # ground the feet found (follow the leader)
        self.over: dict[int, StepOver] = {}  # legs stepping over an edge / feeling down
        self.climb = ClimbPosture()  # the body raised and pitched for a climbing leg
        self.settled = False  # the body at the height asked (the last tick's posture)
        self._prev_hit = np.zeros(N_LEGS, dtype=bool)
        self.lift_from = np.zeros((N_LEGS, 3))  # where each swing lifted from
        self.aep = np.zeros((N_LEGS, 3))  # this tick's swing targets
        self._events: list[str] = []  # what the climbing said this tick
        self._meas: np.ndarray | None = None  # measured feet (pots), this tick
        self._lag = np.zeros(N_LEGS)  # m: measured feet off their last command (xy)
        self._cmds: deque = deque(maxlen=COMMANDS_KEPT)  # (t, feet) commanded (climbing)
        self._cmd_t: float | None = None
        self._uneven = False  # the stance feet stand on more than one plane
        self.seq = None  # a climb sequence over an edge in progress (`_climb_tick`)
        self.voids = Voids()  # where feet found no ground within reach (`ragno.gait.descent`)
        self._refused = ""  # why the walk towards a drop is refused
        self._deep: dict[int, list] = {}  # legs reaching down: [deepest, s since it deepened]

    # ------------------------------------------------------------------ configuration
    @staticmethod
    def _duty(p: GaitPattern, s: GaitSettings) -> float:
        return max(s.duty(p.name), p.duty_min)

    @staticmethod
    def _make_limiter(s: GaitSettings) -> StrideLimiter:
        return StrideLimiter(
            neutral_stance(), min_margin=s.min_margin, joint_speed_max=s.joint_speed_max
        )

    def check(self, s: GaitSettings) -> None:
        """Raise ConfigError if settings cannot be walked (e.g. an unreachable height)."""
        for p in (pattern(g) for g in ("tripod", "ripple", "wave")):
            try:
                p.check_duty(max(s.duty(p.name), p.duty_min))
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
        for label, h in (("body_height", s.body_height), ("sit_height", s.sit_height)):
            try:
                kinematics.joints_from_feet_body(stance_at(h))
            except kinematics.UnreachableError as exc:
                raise ConfigError(f"{label} {h:.3f} m: {exc}") from None
        if max_lift(s.body_height).min() < MIN_LIFT:
            raise ConfigError(
                f"body_height {s.body_height:.3f} m: the feet cannot lift "
                f"{1000 * MIN_LIFT:.0f} mm off the ground from there"
            )

    @property
    def pending_settings(self) -> GaitSettings:
        """The settings in force from the next tick on."""
        return self._pending or self.s

    def update(self, changes: dict) -> GaitSettings:
        """Validate settings changes now (ConfigError); they take effect at the next tick."""
        new = self.pending_settings.updated(changes, source="gait")
        self.check(new)
        self._pending = new
        return new

    def set_velocity(self, vx: float, vy: float, wz: float) -> None:
        self.v_cmd = np.array([vx, vy, wz], dtype=float)

    def command(
        self, action: str | None = None, gait: str | None = None, changes: dict | None = None
    ) -> None:
        """A gait command: action (walk/stand/sit/stop), gait name, settings changes."""
        if action is not None and action not in ACTIONS:
            raise ValueError(f"unknown action {action!r}; known: {', '.join(ACTIONS)}")
        ch = dict(changes or {})
        if gait is not None:
            ch["gait"] = gait
        if ch:
            self.update(ch)
        if action is not None:
            self.action = action

    def _apply(self, new: GaitSettings, t: float) -> list[str]:
        old, self.s = self.s, new
        self.policy.s = new
        if (new.min_margin, new.joint_speed_max) != (old.min_margin, old.joint_speed_max):
            self.limiter = self._make_limiter(new)
        old_gait, self.strat = self.strat.gait, self.policy.strategy(new.gait, new.step_height)
        return self._set_pattern(pattern(self.strat.gait), t, f"gait {old_gait} -> ")

    def _set_pattern(self, pat: GaitPattern, t: float, what: str) -> list[str]:
        # a raised step keeps the commanded vertical foot speed: the swing lasts longer
        duty, period = self._duty(pat, self.s), self.s.period(pat.name) * self.strat.stretch
        if (pat, duty, period) != (self.sched.pattern, self.sched.duty, self.sched.period):
            if self.sched.set_pattern(pat, duty, period, t, self._budget()):
                self.switches += 1
                return [what + pat.name]
        return []

    def observe_reflex(self, t: float, leg: int, kind: str) -> bool:
        """A reflex/events early or missed contact (the reflex service); True if counted."""
        if self.s.strategy_source == "contacts":
            return False
        return self.policy.observe(self.plan_time(t), leg, kind)

    def _budget(self, horizon: float = 4.0, samples: int = 40) -> np.ndarray | None:
        """(6,) s each stance foot can walk on at the present twist before it leaves
        its workspace (inf for swing legs), for choosing how a new pattern is joined."""
        if self.feet is None:
            return None
        taus = np.linspace(0.0, horizon, samples + 1)[1:]
        fut = carry(self.feet, self.v_state, taus[:, None])  # (k, 6, 3)
        ok = guard.reachable(fut)
        first_bad = np.where(ok.all(axis=0), samples, np.argmin(ok, axis=0))
        out = np.where(first_bad < samples, taus[np.minimum(first_bad, samples - 1)], math.inf)
        out[self.sched.swing] = math.inf
        return out

    # ---------------------------------------------------------------------- state
    def ground_z(self) -> float:
        """Body-frame z of a foot on the nominal ground: the body height and the sag."""
        return -(self.height.h - ROBOT.foot_radius) - self.sag

    def reset(self, q18=None, t: float = 0.0, contacts=None) -> None:
        """Take the robot's present posture (measured joints, or the nominal stance).

        Any reachable posture will do (a restart mid-stride): the ground feet (foot
        switches, or the feet on the plane of the lowest ones) give the body height and
        the support plane; a foot in the air is put down where it is (LAND_TIME), then
        every foot off its neutral point is re-placed, one leg at a time and only while
        the other five keep the lift margin, before the gait steps (`recovering`).
        """
        q = kinematics.standing_joints() if q18 is None else np.asarray(q18, dtype=float)
        self.feet = feet = kinematics.feet_body(q)
        ground = ground_feet(feet, contacts)
        h = ROBOT.foot_radius - np.median(feet[ground, 2])
        self.height.h = float(np.clip(h, *START_HEIGHTS))
        self.height.v = 0.0
        self.sag = 0.0
        self.terrain.set_offsets(feet[:, 2] - self.ground_z())
        self.terrain.fit(feet, ground)
        # the gait's plan starts again from this posture: a leg the climb sequence took
        # over mid-swing kept no liftoff (it would never lift again, and the governor
        # would hold the body for it at its reach limit for ever)
        self.sched.halt()
        self.sched.swing[:] = False
        self.holds, self.over, self.climb = Footholds(), {}, ClimbPosture()
        for i in np.flatnonzero(~ground):
            # put down where it is: the second half of a swing from its ground point
            self.terrain.dz[i] = 0.0
            self.base[i] = feet[i]
            self.base[i, 2] = self.ground_z()
            self.lift_h[i] = max(0.0, feet[i, 2] - self.base[i, 2])
            self.u_prev[i] = 0.5
            self.landing[i] = True
            self.cap[i] = 1.0
            self.sched.put_down(i, t, LAND_TIME)
        self.q = q.copy()
        d = np.linalg.norm(feet[:, :2] - self.neutral_points()[:, :2], axis=-1)
        self.to_place = [int(i) for i in np.argsort(-d) if d[i] > RECOVER_TOL or not ground[i]]
        self.recovering = bool(self.to_place)

    # ----------------------------------------------------------------------- the tick
    def step(self, t: float, sensors: Sensors | None = None) -> Tick:
        """One control tick at time t (s, on the stack's clock): the steps of the module doc."""
        sn = sensors or Sensors()
        t = self._plan_clock(t)
        dt = 1.0 / self.s.rate_hz if self.t_prev is None else min(max(t - self.t_prev, 0.0), MAX_DT)
        self.t_prev = t
        events: list[str] = []
        if self._pending is not None:
            events += self._apply(self._pending, t)
            self._pending = None
        if self.feet is None:
            if sn.joints is None:
                return hold_tick(t, self.sched.pattern, kinematics.feet_body(self.q))
            self.reset(sn.joints, t, sn.contacts)
            events.append("initialised from joint state")
        contacts = None if sn.contacts is None else np.asarray(sn.contacts, bool)
        blocked = np.zeros(N_LEGS, bool) if sn.blocked is None else np.asarray(sn.blocked, bool)
        plan_t = None if sn.plan_t is None else self.plan_time(sn.plan_t)
        read_dt = self.readings.read(t, dt, plan_t, contacts, self.sched, self.s.rate_hz)
        self._measure(sn, t, plan_t)
        if self.seq is not None:
            return self._climb_tick(t, dt, sn, contacts, blocked, events)
        events += self._strategy(t, dt, contacts)
        halted = self.action in HALTING or not sn.state_ok
        home = self.home()  # at the posture before this tick's

        h_goal, dz_ground = self._posture(dt, sn, contacts, halted, read_dt)  # 1.

        goal = self._command(dt, halted)  # 2.
        still = not moving(goal) and not moving(self.v_state)
        settled = self.settled = abs(h_goal - self.height.h) < HEIGHT_TOL
        events += self._start_or_stand(t, goal, halted, settled, still, home)

        # 3. Swing feet aim where the next stance is centred for the clamped goal (not the
        # ramping present twist: after a switch to a slower gait they differ a lot).
        aep = touchdown_point(self.neutral_points(), goal, self.sched.stance_time)
        self.aep = aep
        self.sched.advance(dt)
        self._planned_touchdowns(t, dt, aep, dz_ground, contacts)
        events += self._early_touchdowns(t, sn, contacts, blocked)
        if halted:
            self._land_swings(t)
        com_l, rot_lb = self._com_level(), self.level.rot_lb
        self._carry_stance(dt, sn, contacts, still, com_l, rot_lb)

        if not halted:  # 4.
            resting = self.height.h < 0.5 * ROBOT.body_size[2] + BELLY_CLEARANCE
            events += self._liftoffs(t, still, home, com_l, rot_lb, resting)
            if self.recovering:
                events += self._replace_feet(t, settled, com_l, rot_lb, resting)
            if not self.s.climb:
                events += self._probe_holes(t, com_l, rot_lb)

        for i in mask_legs(self.sched.swing):  # 5.
            self._swing(i, self.sched.progress(i, t), aep, dt, dz_ground)
        self._climb_update(dt)
        events += self._events
        self._events = []
        self.q = self._ik(self.feet)
        return self._tick(t, blocked, sn.state_ok, events, com_l)

    def _plan_clock(self, t: float) -> float:
        """The plan's time at the robot's time t. A gap of STALL_PERIODS control periods or
        more since the last tick is a stall (real time: the gait got no CPU, or its state
        came late), through which the robot held its last command: the plan resumes where
        it stopped, one period on, instead of jumping the feet, the body and the searches
        ahead of a robot that did not move (a swing's progress, the body's carry, a foot's
        search all at once: on a step down the body pitched past the walk plane onto the
        edge). In lockstep every tick is one period on: the plan's time is the robot's."""
        period = 1.0 / self.s.rate_hz
        if self._t_robot is not None and t - self._t_robot >= STALL_PERIODS * period - 1e-9:
            before = self._lost
            self._lost += t - self._t_robot - period
            self._pauses.append((t, before, self._lost))
        self._t_robot = t
        return t - self._lost if self._lost else t

    def plan_time(self, t_robot: float) -> float:
        """The plan's time of a command the robot's clock stamped t_robot (a foot-switch
        reading's `plan_t`, a reflex event): before a stall, the time lost up to it."""
        lost = self._lost
        for resumed, before, _after in reversed(self._pauses):
            if t_robot >= resumed - 1e-9:
                break
            lost = before
        return t_robot - lost if lost else t_robot
