"""What the gait engine takes and gives each tick: `Sensors` in, `Tick` out."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ragno.gait.patterns import N_LEGS, GaitPattern
from ragno.gait.scheduler import LegScheduler
from ragno.msgs import LegMode
from ragno.robot import kinematics

SWING_MODE_FROM = 0.15  # swing progress from which the leg is sent as SWING: the
# foot-switch reflex would otherwise catch the foot leaving
# the modes' values, read once (the message enum's attribute lookup costs a tick ~2 us each)
STANCE, SWING, RELEASE = LegMode.LEG_MODE_STANCE, LegMode.LEG_MODE_SWING, LegMode.LEG_MODE_RELEASE


@dataclass
class Sensors:
    """What the robot reported for this tick (None: not available)."""

    joints: np.ndarray | None = None  # (18,) measured joint angles
    contacts: np.ndarray | None = None  # (6,) foot switches
    blocked: np.ndarray | None = None  # (6,) legs blocked by their reflex
    tilt: tuple[float, float] | None = None  # inclinometer roll, pitch
    gyro_z: float | None = None
    # the robot time (s) gyro_z is the mean over: in real time the readings since the last
    # tick, which can be several (ticks the gait missed) or none (0); None: the tick's dt
    gyro_dt: float | None = None
    state_ok: bool = True  # joint state is arriving
    # The time (stamp) of the command the robot was executing when the switches were
    # read (JointState.command_seq's command). The switches are judged against that
    # tick's plan, one control period on (how far the robot gets with a command in a
    # tick), not against the present one: in real time the robot runs behind the gait
    # by its state -> command -> next tick pipeline. None: the last command sent
    # (lockstep, a perfect robot).
    plan_t: float | None = None
    # the tick runs in real time (not lockstep, not a perfect robot): the climb plan's long
    # searches run off the tick (`ragno.gait.planahead`)
    realtime: bool = False
    _feet: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def feet_body(self) -> np.ndarray:
        """(6, 3) the measured feet in the body frame (FK of `joints`), computed once a
        tick for the engine and the odometry alike; read-only."""
        if self._feet is None:
            self._feet = kinematics.feet_body(self.joints)
            self._feet.setflags(write=False)
        return self._feet


@dataclass
class Tick:
    """The engine's output for one tick."""

    t: float
    q: np.ndarray | None  # (18,) joint references; None: hold (no state yet)
    modes: list[int]
    swing: np.ndarray
    phase: np.ndarray
    event_in: np.ndarray  # s to the next touchdown (swing) or liftoff
    margin: float  # m, support margin now (-inf: < 3 feet)
    transitioning: bool
    clamp_reason: str
    gait: GaitPattern
    feet: np.ndarray  # (6, 3) commanded feet, body frame
    twist: np.ndarray  # executed body twist (vx, vy, wz)
    mode: str
    events: list[str] = field(default_factory=list)
    strategy: str = ""  # the caution level and its reason (level > 0)
    # rising to the body height asked (or re-placing the feet) before stepping: a velocity
    # command is not walked yet (gait/phase.standing_up: a planner waits for it)
    standing_up: bool = False

    @property
    def stance(self) -> np.ndarray:
        return ~self.swing


def hold_tick(t: float, gait: GaitPattern, feet: np.ndarray) -> Tick:
    """The tick before the first joint state: hold, every leg in stance."""
    z = np.zeros(N_LEGS)
    return Tick(
        t=t,
        q=None,
        modes=[LegMode.LEG_MODE_STANCE] * N_LEGS,
        swing=np.zeros(N_LEGS, bool),
        phase=z,
        event_in=z.copy(),
        margin=-math.inf,
        transitioning=False,
        clamp_reason="",
        gait=gait,
        feet=feet,
        twist=np.zeros(3),
        mode="waiting for joint state",
        events=[],
        standing_up=True,
    )


def leg_modes(sched: LegScheduler, t: float, blocked, swing) -> list[int]:
    """Each leg's LegMode: RELEASE for a blocked leg (in stance, or a scrape early in a
    swing: go on), SWING once the foot is clear of the ground, else STANCE."""
    modes = []
    for i, (b, sw) in enumerate(zip(blocked.tolist(), swing.tolist(), strict=True)):
        if b:
            modes.append(RELEASE)
        elif sw and sched.progress(i, t) >= SWING_MODE_FROM:
            modes.append(SWING)
        else:
            modes.append(STANCE)
    return modes


def mode_name(action: str, state_ok: bool, stepping: bool, recovering: bool) -> str:
    """What the robot is doing, in words (Tick.mode)."""
    if action == "stop":
        return "stopped"
    if action == "sit":
        return "sitting"
    if not state_ok:
        return "no joint state: holding"
    if stepping:
        return "walking"
    return "recovering: re-placing the feet" if recovering else "standing"
