"""What the gait engine takes and gives each tick: `Sensors` in, `Tick` out."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ragno.gait.patterns import GaitPattern


@dataclass
class Sensors:
    """What the robot reported for this tick (None: not available)."""

    joints: np.ndarray | None = None  # (18,) measured joint angles
    contacts: np.ndarray | None = None  # (6,) foot switches
    blocked: np.ndarray | None = None  # (6,) legs blocked by their reflex
    tilt: tuple[float, float] | None = None  # inclinometer roll, pitch
    gyro_z: float | None = None
    state_ok: bool = True  # joint state is arriving
    # The time (stamp) of the command the robot was executing when the switches were
    # read (JointState.command_seq's command). The switches are judged against that
    # tick's plan, one control period on (how far the robot gets with a command in a
    # tick), not against the present one: in real time the robot runs behind the gait
    # by its state -> command -> next tick pipeline. None: the last command sent
    # (lockstep, a perfect robot).
    plan_t: float | None = None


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

    @property
    def stance(self) -> np.ndarray:
        return ~self.swing
