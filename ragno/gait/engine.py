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
"""

from __future__ import annotations

import functools
import math
import struct
from collections import deque

import numpy as np

from ragno.gait import guard
from ragno.gait.climbing import BUMP_FROM, COMMANDS_KEPT, OVER_REMAINING, ClimbingMixin
from ragno.gait.descent import DescentMixin, Voids
from ragno.gait.floats import array_sum, clip
from ragno.gait.foothold import Footholds, StepOver
from ragno.gait.footing import LIFT_KEY_DECIMALS, ground_feet, max_lift, stance_at
from ragno.gait.heading import HeadingHold, LegYawRate
from ragno.gait.holes import HolesMixin, Probe
from ragno.gait.patterns import N_LEGS, GaitPattern, pattern
from ragno.gait.posture import HeightRamp, Leveler
from ragno.gait.readings import SwitchReadings
from ragno.gait.scheduler import LegScheduler
from ragno.gait.settings import ConfigError, GaitSettings
from ragno.gait.strategy import (
    AUTO,
    BODY,
    ContactWatch,
    GroundWatch,
    Strategy,
    StrategyPolicy,
    base_gait,
)
from ragno.gait.stride import CycleSpec, StrideLimit, StrideLimiter
from ragno.gait.terrain import DZ_MAX, Terrain
from ragno.gait.tick import SWING_MODE_FROM, Sensors, Tick, hold_tick, leg_modes, mode_name
from ragno.gait.trajectory import carry, lift_float, swing_fraction, touchdown_point
from ragno.gait.walkplane import ClimbPosture
from ragno.robot import kinematics, stability
from ragno.robot.geometry import LEG_NAMES, ROBOT, neutral_stance

ACTIONS = ("walk", "stand", "sit", "stop")
HALTING = ("stop", "sit")  # actions under which no leg lifts and the posture holds
HOME_TOL = 0.002  # m: a foot this close to its neutral point need not step
STOP_LANDING = 0.2  # s: a swing foot is put down within this after a stop
EARLY_CONTACT = 0.5  # swing progress after which a closed foot switch is touchdown
SAG_GAIN = 2.0  # 1/s, bandwidth of the sag estimate
SAG_MAX = 0.025  # m
MIN_LIFT = 0.005  # m: a body height that cannot lift a foot this high is refused
SWING_SPEED_MAX = 0.6  # m/s, horizontal: a safety net, the limiter keeps well below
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
HEIGHT_TOL = 0.005  # m: a body this close to a height is at it (settled, sitting)
MOVING = 1e-4  # m/s, rad/s: a twist component beyond this is motion
HALT_ACCEL = 3  # halting, the body slows at this many times the acceleration limits
BELLY_CLEARANCE = 0.003  # m: a body underside this close to the ground rests on it
# a step the servos follow in place at this share of their speed limit: the rest is the
# walking's (the stride limiter scales a command to it)
SERVO_LIFT_HEADROOM = 0.95
STEP_LIMIT_TOL = 5e-4  # m: a step height lowered by less than this is not reported
TILT_STEPS = 2  # per degree: the limiter's attitude grid (its cache hits while it creeps)
SPEC_DECIMALS = 3  # the limiter's grid for heights (m) and plane slopes: to a thousandth
ROT_DECIMALS = 6  # and for the attitude matrix
SERVO_STEP_DECIMALS, SERVO_GZ_DECIMALS = 4, 3  # `_servo_lift`'s cache: 0.1 mm, 1 mm
IK_PULL_STEPS = 12  # bisection steps pulling an unreachable foot towards neutral
CLIMB_SLOPE_DEG = 20.0  # the steepest walk-plane pitch a climb uses (reach.POSTURE_PITCH_DEG)


@functools.lru_cache(maxsize=1024)
def _grid_rotation(roll_deg: float, pitch_deg: float) -> tuple:
    """The limiter's attitude (level <- body) at a grid point, as CycleSpec holds it."""
    rot = kinematics.rpy_matrix(np.radians([roll_deg, pitch_deg, 0.0]))
    return tuple(map(tuple, np.round(rot, ROT_DECIMALS)))


def _tilt_step(rad: float) -> float:
    """np.round(np.degrees(rad) * TILT_STEPS) / TILT_STEPS of a float: the same bits
    (round half to even, the sign of a zero kept)."""
    return _tilt_step_of(math.degrees(rad) * TILT_STEPS) / TILT_STEPS


def _tilt_step_of(x: float) -> float:
    """np.round(x) of a float (`_tilt_step` before its division)."""
    if not math.isfinite(x):
        return float(np.round(x))
    return math.copysign(float(round(x)), x)


def _cell(r: float, half: float) -> tuple[float, float]:
    """The open interval of values that surely round to r on a grid of step 2 * half
    (round half to even or correctly rounded decimals alike): a little less than half
    a step either side, the side of its sign only for a zero (rounding keeps the sign),
    empty for a value not finite."""
    inner = half * (1.0 - 2e-4)
    if not math.isfinite(r):
        return math.inf, -math.inf
    if r != 0.0:
        return r - inner, r + inner
    return (0.0, inner) if math.copysign(1.0, r) > 0 else (-inner, -0.0)


def _moving(v: np.ndarray) -> bool:
    return any(abs(x) > MOVING for x in v.tolist())  # np.any(np.abs(v) > MOVING)


def _legs(mask: np.ndarray) -> list[int]:
    """np.flatnonzero of a (6,) bool array, as a list (a third of its cost)."""
    return [i for i, on in enumerate(mask.tolist()) if on]


def _any(mask: np.ndarray) -> bool:
    """mask.any() of a (6,) bool array (a third of its cost)."""
    return True in mask.tolist()


class GaitEngine(ClimbingMixin, HolesMixin, DescentMixin):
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

    def _strategy(self, t: float, dt: float, contacts) -> list[str]:
        """Own foot-switch events (and in gait auto the body's) into the policy, and the
        walk at its caution level."""
        out = []
        sched = self.sched
        seen = self.readings.new_swing_progress() if self.s.strategy_source != "reflex" else None
        if seen is not None:
            for leg, kind, detail in self.watch.update(*seen, contacts):
                if self.policy.observe(t, leg, kind):
                    out.append(f"{LEG_NAMES[leg]} {kind} contact ({detail})")
        if self.s.gait == AUTO and sched.stepping:
            slope = math.atan(math.hypot(*self.terrain.plane[1:]))
            for kind, detail in self.ground.update(
                dt, self.level.tilt, slope, math.radians(self.s.level_max_deg)
            ):
                if self.policy.observe(t, BODY, kind):
                    out.append(f"{kind} ({detail})")
        why = self.policy.update(t, dt, sched.period, sched.stepping)
        if why is None:
            return out
        old, self.strat = self.strat, self.policy.strategy(self.s.gait, self.s.step_height)
        out.append(f"strategy {why}: {self.strat.describe().split(' (')[0]}")
        return out + self._set_pattern(pattern(self.strat.gait), t, f"gait {old.gait} -> ")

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

    def _posture_key(self) -> bytes:
        # what the neutral points and step heights depend on, bit for bit (a -0.0 is
        # not a 0.0 here): they are computed once per posture, not per call
        return struct.pack("2d", self.height.h, self.sag) + self.terrain.plane.tobytes()

    def neutral_points(self) -> np.ndarray:
        """(6, 3) where the stance feet are centred: the neutral stance on the ground,
        moved along the support plane's tilt as a rotation would (on a leveled slope the
        feet stay under their hips along the ground normal, not straight below them).
        Read-only (computed once per posture)."""
        key = self._posture_key()
        if key != self._neutral_key:
            _, b, c = self.terrain.plane.tolist()
            # stance_at's points moved along the tilt, in floats (numpy's operations)
            n = np.array(
                [
                    (x - b * z, y - c * z, z)
                    for x, y, z in stance_at(self.height.h + self.sag).tolist()
                ]
            )
            n.setflags(write=False)
            self._neutral, self._neutral_key = n, key
        return self._neutral

    def lift_heights(self) -> tuple[float, ...]:
        """(6,) each leg's step height: the setting, or what the leg reaches at its
        swing apex (over its neutral point, on the support plane). Computed once per
        posture and step height."""
        sched = self.sched
        key = (self._posture_key(), self.strat.step_height, sched.pattern.name, sched.duty)
        key += (sched.period,)
        if key == self._lifts_key:
            return self._lifts
        n, gz = self.neutral_points(), self.ground_z()
        a, b, c = self.terrain.plane.tolist()  # Terrain.predict's operations, the plane read once
        heights = [
            -(gz + float(min(max(a + b * x + c * y, -DZ_MAX), DZ_MAX))) + ROBOT.foot_radius
            for x, y, _ in n.tolist()
        ]
        # the answer depends on these figures rounded (`max_lift`'s keys, `_servo_lift`'s
        # gz; its step is the lifts'): kept while each stays inside the cell it was
        # rounded in (`_cell`), with the same settings
        figures = (*heights, gz)
        same = (self.s, self.limiter, *key[1:])
        kept = self._lifts_kept
        if (
            kept is not None
            and all(a is b or a == b for a, b in zip(kept[0], same, strict=True))
            and all(lo < v < hi for v, (lo, hi) in zip(figures, kept[1], strict=True))
        ):
            self._lifts_key = key
            return self._lifts
        lifts = [float(min(self.strat.step_height, max_lift(h)[i])) for i, h in enumerate(heights)]
        servo = self._servo_lift(min(lifts), gz)
        self._servo_limited = servo < min(lifts) - STEP_LIMIT_TOL
        self._lifts, self._lifts_key = tuple(min(v, servo) for v in lifts), key
        cells = [
            _cell(round(v, LIFT_KEY_DECIMALS), 0.5 * 10.0**-LIFT_KEY_DECIMALS) for v in heights
        ]
        cells.append(_cell(round(gz, SERVO_GZ_DECIMALS), 0.5 * 10.0**-SERVO_GZ_DECIMALS))
        self._lifts_kept = (same, cells)
        return self._lifts

    def _servo_lift(self, step: float, gz: float) -> float:
        """The highest step (inf: `step` itself) whose swing the servos follow in place: the
        pattern's swing time fixes how fast a foot must rise and fall, and a step the
        joints cannot follow even standing still would leave the stride limiter no
        walkable command at all (a gait raised by the strategy would stand for good)."""
        sched = self.sched
        # rounded (0.1 mm, 1 mm), so the posture creeping on rough ground hits the cache:
        # the answer is inf (no cap: the step kept to the bit) unless the servos bind
        step, gz = round(step, SERVO_STEP_DECIMALS), round(gz, SERVO_GZ_DECIMALS)
        key = (sched.pattern.name, sched.duty, sched.period, gz, step)
        hit = self._servo_lifts.get(key)
        if hit is not None:
            return hit
        most = SERVO_LIFT_HEADROOM * self.s.joint_speed_max
        lift = step
        for k in range(5):  # the joint speed grows about linearly with the lift
            spec = CycleSpec(sched.pattern, sched.duty, sched.period, lift, gz, self.s.stride)
            ev = self.limiter.evaluate(np.zeros((1, 3)), spec)
            fast = float(ev["speed"][0].max()) if ev["reach_ok"][0].all() else 0.0
            if fast <= most:
                lift = math.inf if k == 0 else lift
                break
            lift *= 0.98 * most / fast
        if len(self._servo_lifts) > 64:
            self._servo_lifts.clear()
        self._servo_lifts[key] = lift
        return lift

    def lift_for(self, i: int) -> float:
        """Leg i's step height (`lift_heights`)."""
        return self.lift_heights()[i]

    def home(self) -> np.ndarray:
        """(6,) bool: stance feet at their neutral points (xy)."""
        # np.linalg.norm of the xy offsets (sqrt of x^2 + y^2), in floats
        rows = zip(
            self.feet.tolist(),
            self.neutral_points().tolist(),
            self.sched.swing.tolist(),
            strict=True,
        )
        return np.array(
            [
                not sw and math.sqrt((x - nx) * (x - nx) + (y - ny) * (y - ny)) < HOME_TOL
                for (x, y, _), (nx, ny, _), sw in rows
            ]
        )

    def _spec(self) -> CycleSpec:
        # rounded, so that the limiter's cache hits while the posture creeps; the last
        # spec is taken again while each of its figures stays inside the cell it was
        # rounded in (`_cells`), which is most ticks
        sched = self.sched
        _, b, c = self.terrain.plane.tolist()
        raw = (min(self.lift_heights()), self.ground_z(), b, c)
        tilt = tuple(math.degrees(v) * TILT_STEPS for v in self.level.tilt.tolist())
        same = (sched.pattern, sched.duty, sched.period, self.s.stride)
        kept = self._spec_kept
        if (
            kept is not None
            and all(a is b for a, b in zip(kept[0], same, strict=True))
            and all(lo < v < hi for v, (lo, hi) in zip(raw + tilt, kept[1], strict=True))
        ):
            return kept[2]
        heights = [round(v, SPEC_DECIMALS) for v in raw]
        steps = [_tilt_step_of(v) for v in tilt]
        spec = CycleSpec(
            sched.pattern,
            sched.duty,
            sched.period,
            heights[0],
            heights[1],
            self.s.stride,
            (heights[2], heights[3]),
            _grid_rotation(*(v / TILT_STEPS for v in steps)),
        )
        cells = [_cell(r, 0.5 * 10.0**-SPEC_DECIMALS) for r in heights]
        cells += [_cell(r, 0.5) for r in steps]
        self._spec_kept = (same, cells, spec)
        return spec

    def _com_level(self) -> np.ndarray:
        return stability.center_of_mass(self.q) @ self.level.rot_lb.T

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
        still = not _moving(goal) and not _moving(self.v_state)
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

        for i in _legs(self.sched.swing):  # 5.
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

    # 1. posture
    def _posture(self, dt: float, sn: Sensors, contacts, halted: bool, read_dt: float):
        """Tilt filtered, body height ramped, sag estimated, terrain and attitude followed.
        Returns (the goal height, how far the nominal ground moved in body z)."""
        s = self.s
        self.level.update(dt, sn.tilt)
        sitting = self.height.h < s.sit_height + HEIGHT_TOL
        if self.action == "sit" and not _any(self.sched.swing):
            h_goal = s.sit_height
        elif halted:
            h_goal = self.height.h  # hold the stance as it is
        else:
            h_goal = s.body_height + self.climb.dz
        z_old = self.ground_z()
        self.height.update(dt, h_goal)
        self._update_sag(dt, sn, contacts)
        dz_ground = self.ground_z() - z_old
        leveling = s.leveling and not sitting and self.action != "sit"
        # A support plane under which not even standing still is walkable (a posture
        # misread at a start, say) is relaxed towards level, whatever the inclinometer,
        # and the sag estimate decays.
        unwalkable = self.limit is not None and not self.limit.standing_ok
        if unwalkable:
            self.sag *= 1.0 - min(1.0, SAG_GAIN * dt)
        if not (halted and not _any(self.sched.swing)):  # holding a stance: nothing moves
            rates = None if unwalkable else self.level.rates(leveling, s.level_gain)
            self._follow_terrain(dt, contacts, rates, read_dt)
        return h_goal, dz_ground

    def _follow_terrain(self, dt: float, contacts, rates, read_dt: float) -> None:
        """The support plane through the stance feet; the attitude leveled at `rates`
        (None: relaxed to the plane)."""
        s = self.s
        hold = self._reach_down(dt)
        climbing = self.climb.climbing
        moved = self.terrain.update(
            dt,
            self.feet,
            ~self.sched.swing,
            contacts,
            rates,
            s.level_gain,
            math.radians(CLIMB_SLOPE_DEG if climbing else s.level_max_deg),
            search_dt=read_dt,
            tilt_goal=self.climb.b_goal,
            hold=hold,
        )
        if any(moved):
            self.holds.shift(*moved)
            for so in self.over.values():
                so.shift(*moved)
        # Going down, climbing or not, a foot that finds no ground feels for it by the
        # stance search (`Terrain`): the climb sequence's step down does not get the body
        # over the edge yet, and feeling down in the air did worse than the search.
        if s.climb:
            self.terrain.exhausted[:] = False

    # 2. command
    def _command(self, dt: float, halted: bool) -> np.ndarray:
        """The commanded twist clamped to what the present pattern can walk (`limit`, with
        the reason), then acceleration-limited into `v_state`. Returns the clamped goal."""
        s = self.s
        walking = self.action == "walk" and not halted and not self.recovering
        want = self.strat.speed_scale * self.v_cmd if walking else np.zeros(3)
        want = self._refuse_drops(want)
        self.limit = self.limiter.limit(want, self._spec())
        goal = self.limit.twist
        k = HALT_ACCEL if halted else 1
        # v_state += np.clip(goal - v_state, -acc, acc), acc = accel * dt * k, in floats
        self.v_state[:] = [
            v + clip(g - v, -(a * dt * k), a * dt * k)
            for g, v, a in zip(
                goal,
                self.v_state.tolist(),
                (s.max_accel, s.max_accel, s.max_yaw_accel),
                strict=True,
            )
        ]
        return np.array(goal, dtype=float)

    def _start_or_stand(self, t, goal, halted: bool, settled: bool, still: bool, home):
        """Start stepping at the body height asked for (standing up first, then the feet
        home); stand once still with every foot down, home (or halted)."""
        sched = self.sched
        if (
            not halted
            and not sched.stepping
            and settled
            and not self.recovering
            and (_moving(goal) or False in home.tolist())
        ):
            sched.start(t)
            return ["stepping"]
        if sched.stepping and still and not _any(sched.swing) and (halted or not _any(~home)):
            sched.halt()
            return ["standing"]
        return []

    # 3. touchdowns and stance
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
        for i in _legs(sched.swing & ~hit & ~self.landing & self.s.climb):
            if i not in self.over and sched.progress(i, t_read) >= BUMP_FROM:
                if self._obstructed(i, landing=False):
                    events += self._bump(i, t)  # something stops the leg on its way
        for i in _legs(sched.swing & hit):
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

    # 4. liftoffs
    def _liftoffs(self, t: float, still: bool, home, com_l, rot_lb, resting: bool) -> list[str]:
        """Due legs lift if the stability guard allows it, at full or reduced body speed;
        standing still, a leg already home skips its step."""
        sched, events = self.sched, []
        if self.over:
            return events  # one leg over an edge at a time, the others on the ground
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
                self._bearing(),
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
                self._bearing(),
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

    # 5. swing feet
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

    def _update_sag(self, dt: float, sn: Sensors, contacts) -> None:
        """The paper's potentiometer loop: stance feet measured higher than commanded
        (the servos give under load) are commanded that much lower."""
        if sn.joints is None or not sn.state_ok:
            return
        loaded = (~self.sched.swing & (True if contacts is None else contacts)).tolist()
        if loaded.count(True) < 3:
            return
        meas = sn.feet_body()
        # The servo error under load, filtered (not integrated: a servo deadband would
        # wind an integral up for ever); np.mean's sum and division in floats
        rows = zip(loaded, meas.tolist(), self.feet.tolist(), strict=True)
        errs = [m[2] - f[2] for on, m, f in rows if on]
        err = array_sum(errs) / len(errs)
        a = min(1.0, SAG_GAIN * dt)
        self.sag = float(clip(self.sag + a * (err - self.sag), 0.0, SAG_MAX))

    def _touchdown(self, i: int, t: float, early: bool, contact: bool | None) -> None:
        self.sched.touchdown(i, t)
        dz = self.feet[i, 2] - self.ground_z()
        self.terrain.landed(i, dz, early, contact)
        if contact is not False:
            self.holds.add(self.feet[i, :2], dz)
        self.over.pop(i, None)
        self.landing[i] = False
        self.cap[i] = 1.0

    # the output
    def _tick(self, t: float, blocked, state_ok: bool, events: list[str], com_l) -> Tick:
        sched = self.sched
        swing = sched.swing.copy()
        phase, event_in = (np.array(v) for v in sched.leg_phases(t))
        self.readings.record(t, sched)
        return Tick(
            t=t,
            q=self.q.copy(),
            modes=leg_modes(sched, t, blocked, swing),
            swing=swing,
            phase=phase,
            event_in=event_in,
            margin=guard.margin(self.feet, ~swing, com_l, self.level.rot_lb),
            transitioning=sched.transitioning,
            clamp_reason="; ".join(r for r in self._clamp_reasons() if r),
            gait=sched.pattern,
            feet=self.feet.copy(),
            twist=self.v_exec.copy(),
            mode=mode_name(self.action, state_ok, sched.stepping, self.recovering),
            events=events,
            strategy=self.strat.describe() if self.strat.level else "",
            standing_up=not sched.stepping and (self.recovering or not self.settled),
        )

    def _clamp_reasons(self) -> list[str]:
        """What limits the walk now: the stride limiter, the strategy, the governor, the
        femur's range."""
        reasons = [self.limit.reason if self.limit is not None else "", self._refused]
        if self.strat.level:
            reasons.append(self.strat.describe())
        if _moving(self.v_state):
            reasons.append(self._slow_reason)
        lift_h = min(self.lift_heights())
        if lift_h < self.strat.step_height - STEP_LIMIT_TOL and self.sched.stepping:
            why = (
                f"servo speed in a {self.sched.period:.2f} s {self.sched.pattern.name} cycle"
                if self._servo_limited
                else f"femur range at body height {self.height.h:.3f} m"
            )
            reasons.append(
                f"step height {self.strat.step_height:.3f} m limited to {lift_h:.3f} m ({why})"
            )
        return reasons
