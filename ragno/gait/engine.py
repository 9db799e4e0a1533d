"""The gait engine: velocity and gait commands in, 18 joint references and leg phases out, per tick.

Pure and deterministic (time comes in with every `step`), so the service, the tests and
the benchmarks run the same code. One tick:

1. posture: leveling angles from the inclinometer, heading from the gyro, body height;
2. the commanded twist, clamped to what the present pattern can walk (`StrideLimiter`,
   with the reason), then acceleration-limited;
3. the scheduler's touchdowns (or an early one on the foot switch), then a governor that
   slows the body if a stance foot would leave its workspace or the support margin
   would run out (a late leg, a transition), then the stance feet carried by the body;
4. liftoffs, each only if the feet left on the ground keep the centre of mass inside
   their polygon by `lift_margin` for the whole swing, no neighbour is in the air and
   the pattern's swing count is not exceeded — this is what keeps a gait switch
   statically stable at every tick;
5. swing feet blended towards their touchdown points, IK, support margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ragno import kinematics, stability
from ragno.gait.patterns import N_LEGS, NEIGHBOURS, GaitPattern, pattern
from ragno.gait.posture import HeadingHold, HeightRamp, Leveler
from ragno.gait.scheduler import LegScheduler
from ragno.gait.settings import ConfigError, GaitSettings
from ragno.gait.stride import CycleSpec, StrideLimit, StrideLimiter
from ragno.gait.trajectory import carry, lift, swing_step
from ragno.msgs import LegMode
from ragno.robot import LEG_NAMES, ROBOT, neutral_stance

ACTIONS = ("walk", "stand", "sit", "stop")
HOME_TOL = 0.002          # m: a foot this close to its neutral point need not step
EARLY_CONTACT = 0.5       # swing progress after which a closed foot switch is touchdown
SWING_MODE_FROM = 0.15    # swing progress from which the leg is sent as SWING: the
                          # foot-switch reflex would otherwise catch the foot leaving
DZ_RATE = 0.03            # m/s a foot off the ground plane settles at, in stance
SAG_GAIN = 2.0            # 1/s, bandwidth of the sag estimate
SAG_MAX = 0.025           # m
STOP_LANDING = 0.2        # s: a swing foot is put down within this after a stop
GOVERNOR_LOOKAHEAD = 0.12  # s
SWING_SPEED_MAX = 0.6     # m/s, horizontal: a safety net, the limiter keeps well below
_NEIGH = [[b for a, b in NEIGHBOURS if a == i] + [a for a, b in NEIGHBOURS if b == i]
          for i in range(N_LEGS)]


@dataclass
class Sensors:
    """What the robot reported for this tick (None: not available)."""

    joints: np.ndarray | None = None        # (18,) measured joint angles
    contacts: np.ndarray | None = None      # (6,) foot switches
    blocked: np.ndarray | None = None       # (6,) legs blocked by their reflex
    tilt: tuple[float, float] | None = None  # inclinometer roll, pitch
    gyro_z: float | None = None
    state_ok: bool = True                    # joint state is arriving


@dataclass
class Tick:
    """The engine's output for one tick."""

    t: float
    q: np.ndarray | None                # (18,) joint references; None: hold (no state yet)
    modes: list[int]
    swing: np.ndarray
    phase: np.ndarray
    event_in: np.ndarray                # s to the next touchdown (swing) or liftoff
    margin: float                       # m, support margin now (-inf: < 3 feet)
    transitioning: bool
    clamp_reason: str
    gait: GaitPattern
    feet_g: np.ndarray                  # (6, 3) commanded feet, gait frame
    feet_b: np.ndarray                  # (6, 3) commanded feet, body frame
    twist: np.ndarray                   # executed body twist (vx, vy, wz)
    mode: str
    stepping: bool
    events: list[str] = field(default_factory=list)

    @property
    def stance(self) -> np.ndarray:
        return ~self.swing


class GaitEngine:
    """Tripod, ripple and wave in any direction, switched online; see the module doc."""

    def __init__(self, settings: GaitSettings | None = None):
        self.s = settings or GaitSettings()
        self.check(self.s)
        self.neutral = neutral_stance()
        self.r_foot = ROBOT.foot_radius
        self.limiter = self._make_limiter(self.s)
        pat = pattern(self.s.gait)
        self.sched = LegScheduler(pat, self._duty(pat, self.s), self.s.period(pat.name))
        self.height = HeightRamp(self.s.body_height)
        self.level = Leveler()
        self.heading = HeadingHold()
        self.feet: np.ndarray | None = None      # (6, 3) in G
        self.dz = np.zeros(N_LEGS)                # foot offsets from the ground plane
        self.sag = 0.0                            # m the servos give under the body's weight
        self.base = np.zeros((N_LEGS, 3))         # swing: ground-level point of the path
        self.u_prev = np.zeros(N_LEGS)
        self.lift_h = np.zeros(N_LEGS)
        self.landing = np.zeros(N_LEGS, dtype=bool)
        self.v_cmd = np.zeros(3)
        self.v_state = np.zeros(3)
        self.v_exec = np.zeros(3)
        self.action = "walk"
        self.limit: StrideLimit | None = None
        self.q = kinematics.standing_joints()
        self.t_prev: float | None = None
        self.switches = 0
        self._pending: GaitSettings | None = None
        self._governor_reason = ""

    # ------------------------------------------------------------------ configuration
    @staticmethod
    def _duty(p: GaitPattern, s: GaitSettings) -> float:
        return max(s.duty(p.name), p.duty_min)

    def _make_limiter(self, s: GaitSettings) -> StrideLimiter:
        return StrideLimiter(neutral_stance(), min_margin=s.min_margin,
                             joint_speed_max=s.joint_speed_max)

    def check(self, s: GaitSettings) -> None:
        """Raise ConfigError if settings cannot be walked (e.g. an unreachable height)."""
        for p in (pattern(g) for g in ("tripod", "ripple", "wave")):
            try:
                p.check_duty(max(s.duty(p.name), p.duty_min))
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
        n = neutral_stance()
        for label, h, lift_h in (("body_height", s.body_height, s.step_height),
                                 ("sit_height", s.sit_height, 0.0)):
            feet = n.copy()
            feet[:, 2] = -(h - ROBOT.foot_radius) + lift_h
            for pts in (feet, n * [1, 1, 0] + [0, 0, -(h - ROBOT.foot_radius)]):
                try:
                    kinematics.joints_from_feet_body(pts)
                except kinematics.UnreachableError as exc:
                    what = f"{label} {h:.3f} m" + (f" with step_height {lift_h:.3f} m"
                                                   if lift_h else "")
                    raise ConfigError(f"{what}: {exc}") from None

    def update(self, changes: dict) -> GaitSettings:
        """Validate settings changes now; they take effect at the next tick."""
        new = self.pending_settings.updated(changes, source="gait")
        self.check(new)
        self._pending = new
        return new

    @property
    def pending_settings(self) -> GaitSettings:
        """The settings in force from the next tick on."""
        return self._pending or self.s

    def set_velocity(self, vx: float, vy: float, wz: float) -> None:
        self.v_cmd = np.array([vx, vy, wz], dtype=float)

    def command(self, action: str | None = None, gait: str | None = None,
                changes: dict | None = None) -> None:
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
        events = []
        if (new.min_margin, new.joint_speed_max) != (old.min_margin, old.joint_speed_max):
            self.limiter = self._make_limiter(new)
        pat = pattern(new.gait)
        duty, period = self._duty(pat, new), new.period(pat.name)
        if (pat, duty, period) != (self.sched.pattern, self.sched.duty, self.sched.period):
            if self.sched.set_pattern(pat, duty, period, t):
                self.switches += 1
                events.append(f"gait {old.gait} -> {new.gait}")
        return events

    # ---------------------------------------------------------------------- state
    @property
    def initialised(self) -> bool:
        return self.feet is not None

    def ground_z(self) -> float:
        """z in G of a foot on the ground: the body height, plus the measured sag."""
        return -(self.height.h - self.r_foot) - self.sag

    def reset(self, q18=None) -> None:
        """Take the robot's present posture (measured joints, or the nominal stance)."""
        q = kinematics.standing_joints() if q18 is None else np.asarray(q18, dtype=float)
        feet_b = kinematics.feet_body(q)
        self.feet = feet_b @ self.level.rot_bg      # G <- B (rot_bg is orthonormal)
        h = float(np.clip(self.r_foot - np.median(self.feet[:, 2]), 0.02, 0.12))
        self.height.h = h
        self.sag = 0.0
        self.dz = self.feet[:, 2] - self.ground_z()
        self.q = q.copy()

    def home(self) -> np.ndarray:
        """(6,) bool: feet at their neutral points (xy) and on the ground plane."""
        d = np.linalg.norm(self.feet[:, :2] - self.neutral[:, :2], axis=-1)
        return (d < HOME_TOL) & ~self.sched.swing

    def _spec(self) -> CycleSpec:
        # rounded so that the limiter's cache hits while the posture creeps
        lv = self.level
        r = np.round(np.degrees([lv.roll, lv.pitch, lv.tilt[0], lv.tilt[1]]) * 2) / 2
        rot_bg = kinematics.rpy_matrix(np.radians([r[0], r[1], 0.0])).T
        rot_lb = kinematics.rpy_matrix(np.radians([r[2], r[3], 0.0]))
        return CycleSpec(self.sched.pattern, self.sched.duty, self.sched.period,
                         self.s.step_height, round(self.ground_z(), 3), self.s.stride,
                         tuple(map(tuple, np.round(rot_bg, 6))),
                         tuple(map(tuple, np.round(rot_lb, 6))))

    # ---------------------------------------------------------------- geometry helpers
    def _level_pts(self, feet_g: np.ndarray) -> np.ndarray:
        return feet_g @ (self.level.rot_lb @ self.level.rot_bg).T

    def _com_level(self) -> np.ndarray:
        return stability.center_of_mass(self.q) @ self.level.rot_lb.T

    def _margin(self, feet_g: np.ndarray, support: np.ndarray, com_l=None):
        """Support margin (...,) of feet (..., 6, 3) in G with the legs `support` (6,)."""
        if support.sum() < 3:
            return np.full(feet_g.shape[:-2], -math.inf) if feet_g.ndim > 2 else -math.inf
        com_l = self._com_level() if com_l is None else com_l
        m = stability.polygon_margin(com_l, self._level_pts(feet_g), support)
        return m if feet_g.ndim > 2 else float(m)

    def _reachable(self, feet_g: np.ndarray) -> np.ndarray:
        """(..., 6) bool: feet (..., 6, 3) in G reachable with the present posture."""
        _, ok = kinematics.joints_from_feet_body(feet_g @ self.level.rot_bg.T,
                                                 raise_on_error=False)
        return ok

    def _may_lift(self, i: int, twist, duration: float, com_l) -> bool:
        sw = self.sched.swing
        if sw.sum() >= self.sched.pattern.max_swing:
            return False
        if any(sw[j] for j in _NEIGH[i]):
            return False
        if self.height.h < 0.5 * ROBOT.body_size[2] + 0.003:
            return True                 # the body rests on the ground
        support = ~sw
        support[i] = False
        # the margin is concave along a straight body motion: its ends and middle suffice
        taus = np.array([0.0, 0.5 * duration, duration])[:, None]
        fut = carry(self.feet, np.asarray(twist)[None, :], taus)
        return bool(np.all(self._margin(fut, support, com_l) >= self.s.lift_margin))

    def _governor(self, twist, com_l, dt: float) -> float:
        """Largest scale of the twist that keeps every stance foot reachable until it
        lifts (at most a short lookahead) and the support margin from falling below half
        the lift margin."""
        sched = self.sched
        stance = ~sched.swing
        if not np.any(np.abs(twist) > 1e-9) or stance.sum() < 3:
            return 1.0
        now = self._margin(self.feet, stance, com_l)
        floor = min(0.5 * self.s.lift_margin, now)
        to_lift = np.where(np.isfinite(sched.next_lift),
                           (sched.next_lift - sched.phi) * sched.period, GOVERNOR_LOOKAHEAD)
        tau = np.clip(to_lift, 0.0, GOVERNOR_LOOKAHEAD) + dt
        scales = np.array([1.0, 0.75, 0.5, 0.25])
        tws = scales[:, None, None] * np.asarray(twist)[None, None, :]      # (4, 1, 3)
        ok = self._reachable(carry(self.feet, tws, tau[None, :]))          # (4, 6)
        margin = self._margin(carry(self.feet, tws, GOVERNOR_LOOKAHEAD), stance, com_l)
        for k, g in enumerate(scales):
            if not np.all(ok[k][stance]):
                bad = int(np.flatnonzero(stance & ~ok[k])[0])
                self._governor_reason = f"slowing: leg {LEG_NAMES[bad]} at its reach limit"
                continue
            if margin[k] < floor - 1e-6:
                self._governor_reason = "slowing: support margin"
                continue
            if g == 1.0:
                self._governor_reason = ""
            return float(g)
        return 0.0

    def _ik(self, feet_g: np.ndarray) -> np.ndarray:
        feet_b = feet_g @ self.level.rot_bg.T
        q, ok = kinematics.joints_from_feet_body(feet_b, raise_on_error=False)
        if np.all(ok):
            return q
        # Out of reach (a transient the limiter did not foresee): pull the foot towards
        # its neutral point just enough, and otherwise keep the leg where it was.
        n = self.neutral.copy()
        n[:, 2] = self.ground_z()
        n_b = n @ self.level.rot_bg.T
        q = q.reshape(6, 3)
        for i in np.flatnonzero(~ok):
            lo, hi = 0.0, 1.0
            for _ in range(12):
                mid = 0.5 * (lo + hi)
                p = n_b[i] + mid * (feet_b[i] - n_b[i])
                if self._leg_ok(i, p):
                    lo = mid
                else:
                    hi = mid
            p = n_b[i] + lo * (feet_b[i] - n_b[i])
            qi = self._leg_q(i, p)
            q[i] = qi if qi is not None else self.q.reshape(6, 3)[i]
        return q.reshape(18)

    @staticmethod
    def _leg_q(i: int, p_b):
        base = kinematics._BASES[i]
        p = (np.asarray(p_b) - base[:3, 3]) @ base[:3, :3]
        q, ok, _ = kinematics.leg_ik_batch(p, ROBOT.legs[i].side)
        return q if bool(ok) else None

    def _leg_ok(self, i: int, p_b) -> bool:
        return self._leg_q(i, p_b) is not None

    # ----------------------------------------------------------------------- the tick
    def step(self, t: float, sensors: Sensors | None = None) -> Tick:
        """One control tick at time t (s, on the stack's clock)."""
        sn = sensors or Sensors()
        dt = 1.0 / self.s.rate_hz if self.t_prev is None else min(max(t - self.t_prev, 0.0),
                                                                   0.2)
        self.t_prev = t
        events: list[str] = []
        if self._pending is not None:
            events += self._apply(self._pending, t)
            self._pending = None
        if self.feet is None:
            if sn.joints is None:
                return self._hold_tick(t)
            self.reset(sn.joints)
            events.append("initialised from joint state")
        sched = self.sched

        # 1. posture
        sitting = self.height.h < self.s.sit_height + 0.005
        self.level.update(dt, sn.tilt, self.s.leveling, self.s.level_gain,
                          math.radians(self.s.level_max_deg),
                          active=not sitting and self.action != "sit")
        halted = self.action in ("stop", "sit") or not sn.state_ok
        allow_lift = not halted
        home = self.home()
        if self.action == "sit" and not sched.swing.any():
            h_goal = self.s.sit_height
        elif halted:
            h_goal = self.height.h
        elif sitting and not home.all():
            h_goal = self.height.h      # step the feet home first, then stand up
        else:
            h_goal = self.s.body_height
        z_old = self.ground_z()
        self.height.update(dt, h_goal)
        self._update_sag(dt, sn)
        dz_ground = self.ground_z() - z_old
        # feet off the ground plane (start-up posture, an early touchdown) settle onto it
        step_dz = DZ_RATE * dt
        self.dz -= np.clip(self.dz, -step_dz, step_dz) * ~sched.swing

        # 2. command: clamp, then ramp
        want = self.v_cmd if (self.action == "walk" and not halted) else np.zeros(3)
        self.limit = self.limiter.limit(want, self._spec())
        goal = np.asarray(self.limit.twist)
        acc = np.array([self.s.max_accel, self.s.max_accel, self.s.max_yaw_accel]) * dt
        if halted:
            acc *= 3.0
        self.v_state += np.clip(goal - self.v_state, -acc, acc)
        moving_goal = bool(np.any(np.abs(goal) > 1e-4))
        still = not moving_goal and not np.any(np.abs(self.v_state) > 1e-4)

        # start / stop stepping
        if allow_lift and not sched.stepping and (moving_goal or not home.all()):
            sched.start(t)
            events.append("stepping")
        elif sched.stepping and still and not sched.swing.any() and (home.all()
                                                                    or not allow_lift):
            sched.halt()
            events.append("standing")

        # 3. touchdowns, governor, stance motion
        sched.advance(dt)
        for i in sched.due_touchdowns(t):
            self._touchdown(i, t)
        if self.s.contact_touchdown and (sn.contacts is not None or sn.blocked is not None):
            contact = np.zeros(6, bool) if sn.contacts is None else np.asarray(sn.contacts, bool)
            blocked = np.zeros(6, bool) if sn.blocked is None else np.asarray(sn.blocked, bool)
            for i in np.flatnonzero(sched.swing & (contact | blocked)):
                u = sched.progress(i, t)
                if u < EARLY_CONTACT:
                    continue        # a scrape: a blocked leg is released (see _tick)
                if blocked[i] and sn.joints is not None:
                    # The reflex froze the leg where it met the ground: continue from
                    # where the foot really is, not where the plan had got to.
                    self.feet[i] = kinematics.feet_body(sn.joints)[i] @ self.level.rot_bg
                    events.append(f"{LEG_NAMES[i]} blocked at u={u:.2f}: touchdown")
                self._touchdown(i, t, early=True)
        if halted:
            for i in np.flatnonzero(sched.swing & ~self.landing):
                sched.cut_swing(i, t, STOP_LANDING)
                self.landing[i] = True
        com_l = self._com_level()
        wz_corr = self.heading.update(dt, sn.gyro_z, float(self.v_state[2]), sched.stepping,
                                      self.s.heading_hold, self.s.heading_gain)
        twist = self.v_state + np.array([0.0, 0.0, wz_corr])
        g = self._governor(twist, com_l, dt)
        self.v_exec = g * twist
        stance = ~sched.swing
        self.feet[stance] = carry(self.feet[stance], self.v_exec, dt)
        self.feet[stance, 2] = self.ground_z() + self.dz[stance]

        # 4. liftoffs
        for i in sched.due_liftoffs():
            if still and home[i] and abs(self.dz[i]) < HOME_TOL:
                sched.skip(i, t)
                continue
            duration = (sched.planned_td[i] - sched.phi) * sched.period
            duration = max(duration, sched.min_swing * sched.swing_time)
            if self._may_lift(i, self.v_exec, duration, com_l):
                sched.liftoff(i, t)
                self.base[i] = self.feet[i]
                self.u_prev[i] = 0.0
                self.lift_h[i] = self.s.step_height
                self.landing[i] = False

        # 5. swing feet
        # Touchdown points for the twist the next stance will walk (the clamped goal, not
        # the ramping present one: after a switch to a slower gait they differ a lot).
        aep = carry(self._neutral_g(), goal, -0.5 * sched.stance_time)
        for i in np.flatnonzero(sched.swing):
            u = sched.progress(i, t)
            target = self.base[i].copy() if self.landing[i] else aep[i].copy()
            target[2] = self.ground_z()
            nxt = swing_step(self.base[i], target, self.u_prev[i], u)
            # a target that moved far (a reversed command) must not whip the foot
            d = nxt[:2] - self.base[i, :2]
            cap = SWING_SPEED_MAX * dt
            if np.hypot(*d) > cap:
                nxt[:2] = self.base[i, :2] + d * (cap / np.hypot(*d))
            self.base[i] = nxt
            if self.landing[i]:
                self.base[i, 2] += dz_ground
            self.u_prev[i] = u
            self.feet[i] = self.base[i]
            self.feet[i, 2] += self.lift_h[i] * float(lift(u))
        self.q = self._ik(self.feet)
        return self._tick(t, sn, events, com_l)

    def _update_sag(self, dt: float, sn: Sensors) -> None:
        """The paper's potentiometer loop: stance feet measured higher than commanded
        (the servos give under load) are commanded lower by that much (an I-term)."""
        if sn.joints is None or not sn.state_ok:
            return
        loaded = ~self.sched.swing
        if sn.contacts is not None:
            loaded &= np.asarray(sn.contacts, bool)
        if loaded.sum() < 3:
            return
        meas = kinematics.feet_body(sn.joints) @ self.level.rot_bg       # G
        # The servo error under load, filtered (not integrated: a servo deadband would
        # wind an integral up for ever). Commanding the feet lower by it cancels it.
        err = float(np.mean(meas[loaded, 2] - self.feet[loaded, 2]))
        a = min(1.0, SAG_GAIN * dt)
        self.sag = float(np.clip(self.sag + a * (err - self.sag), 0.0, SAG_MAX))

    def _neutral_g(self) -> np.ndarray:
        n = self.neutral.copy()
        n[:, 2] = self.ground_z()
        return n

    def _touchdown(self, i: int, t: float, early: bool = False) -> None:
        self.sched.touchdown(i, t)
        self.dz[i] = self.feet[i, 2] - self.ground_z() if early else 0.0
        if not early:
            self.feet[i, 2] = self.ground_z()
        self.landing[i] = False

    def _hold_tick(self, t: float) -> Tick:
        z = np.zeros(N_LEGS)
        feet = kinematics.feet_body(self.q)
        return Tick(t, None, [LegMode.LEG_MODE_STANCE] * N_LEGS, np.zeros(N_LEGS, bool), z,
                    z.copy(), -math.inf, False, "", self.sched.pattern, feet, feet,
                    np.zeros(3), "waiting", False, [])

    def _tick(self, t: float, sn: Sensors, events: list[str], com_l) -> Tick:
        sched = self.sched
        swing = sched.swing.copy()
        blocked = np.zeros(N_LEGS, bool) if sn.blocked is None else np.asarray(sn.blocked,
                                                                                 bool)
        modes = []
        for i in range(N_LEGS):
            if blocked[i]:          # in stance, or a scrape early in a swing: go on
                modes.append(LegMode.LEG_MODE_RELEASE)
            elif swing[i] and sched.progress(i, t) >= SWING_MODE_FROM:
                modes.append(LegMode.LEG_MODE_SWING)
            else:
                modes.append(LegMode.LEG_MODE_STANCE)
        phase = np.zeros(N_LEGS)
        event_in = np.zeros(N_LEGS)
        for i in range(N_LEGS):
            phase[i], event_in[i] = sched.leg_phase(i, t)
        reason = self.limit.reason if self.limit is not None else ""
        if not reason and self._governor_reason and np.any(np.abs(self.v_state) > 1e-4):
            reason = self._governor_reason
        if self.action in ("stop", "sit") or not sn.state_ok:
            mode = "stopped" if self.action == "stop" else (
                "sitting" if self.action == "sit" else "no joint state: holding")
        else:
            mode = "walking" if sched.stepping else "standing"
        return Tick(t, self.q.copy(), modes, swing, phase, event_in,
                    self._margin(self.feet, ~swing, com_l), sched.transitioning, reason,
                    sched.pattern, self.feet.copy(), self.feet @ self.level.rot_bg.T,
                    self.v_exec.copy(), mode, sched.stepping, events)
