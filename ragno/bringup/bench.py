"""The robot on the bench, seen through its serial link: readings in joint units, slow moves.

References sent here are *joint* pulse widths (what a perfectly mounted servo would need);
the master adds the configured offsets. Potentiometers sit on the joints: a reading c is
the joint pulse width ``1500 + (c - c_neutral) * us_per_count``, where ``c_neutral`` is the
count at joint neutral (`neutral_counts`, from the calibration file's pot model).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ragno.link import convert
from ragno.link import protocol as sp
from ragno.link.session import Session
from ragno.robot import kinematics
from ragno.robot.geometry import LEG_NAMES

FRAME_S = 0.02  # the servos' 50 Hz frame: one SET_REFS per frame during moves
SLOW_US_PER_S = 300.0  # bring-up moves: at most this fast on any servo (~34 deg/s)
# After a move the readings settle: unchanged within STILL_US over STILL_FRAMES frames (at
# least SETTLE_MIN_S, at most SETTLE_MAX_S): robot time, whatever the link's pace.
STILL_US, STILL_FRAMES = 2.5, 3
SETTLE_MIN_S, SETTLE_MAX_S = 0.1, 4.0
MAX_STEP_S = 0.1  # a late frame moves the references at most this much of the speed
LIFT_M = 0.02  # a foot lifted this high is in the air (the femur has ~3 cm above the stance)
N_SERVOS, N_LEGS, JOINTS = sp.NUM_SERVOS, sp.NUM_LEGS, sp.JOINTS_PER_LEG


class BenchError(Exception):
    """The robot stopped answering or reported a fault during a move; nothing more is sent."""


@dataclass
class Reading:
    """One MEASUREMENT in joint units."""

    joint_us: np.ndarray  # (18,) joint pulse widths from the pots
    pots: np.ndarray  # (18,) raw counts
    switches: np.ndarray  # (6,) closed
    leg_faults: np.ndarray  # (6,) leg does not answer on SPI
    roll: float
    pitch: float
    accel_counts: tuple[int, int]
    status: int
    errors: int


def neutral_counts(cal: convert.Calibration) -> np.ndarray:
    """Pot counts at joint neutral under the calibration file's pot model."""
    return cal.pot_center + cal.offsets_us / cal.pot_us_per_count


def standing_us() -> np.ndarray:
    """The standing pose as joint pulse widths."""
    return kinematics.angles_to_pulses_us(kinematics.standing_joints())


def lifted_us(leg: int, height: float = LIFT_M) -> np.ndarray:
    """The standing pose with one foot raised `height` m (negative: pressed down)."""
    feet = kinematics.feet_body(kinematics.standing_joints())
    feet[leg, 2] += height
    return kinematics.angles_to_pulses_us(kinematics.joints_from_feet_body(feet))


class Bench:
    """Slow, checked moves: every frame the references go out and a reading comes back; a
    missing reply or a new leg fault stops the move (BenchError)."""

    def __init__(self, session: Session, cal: convert.Calibration, log=print):
        self.s, self.cal, self.log = session, cal, log
        self.c_neutral = neutral_counts(cal)
        self.refs: np.ndarray | None = None
        self.allowed_faults = np.zeros(N_LEGS, dtype=bool)

    def read(self) -> Reading:
        m = self.s.measurement()
        if m is None:
            raise BenchError(f"no MEASUREMENT from {self.s.url} within {self.s.timeout_s:g} s")
        pots = np.asarray(m.pots, dtype=float)
        ax, ay = convert.accel_to_si(m.accel_x, m.accel_y, self.cal)
        roll, pitch = convert.inclination(ax, ay)
        return Reading(
            joint_us=kinematics.PULSE_NEUTRAL_US
            + (pots - self.c_neutral) * self.cal.pot_us_per_count,
            pots=pots,
            switches=np.asarray(m.foot_switches, dtype=bool),
            leg_faults=np.asarray(m.leg_faults, dtype=bool),
            roll=roll,
            pitch=pitch,
            accel_counts=(m.accel_x, m.accel_y),
            status=int(m.status),
            errors=int(m.errors),
        )

    def _checked(self, r: Reading) -> Reading:
        new = r.leg_faults & ~self.allowed_faults
        if np.any(new):
            legs = ", ".join(LEG_NAMES[i] for i in np.flatnonzero(new))
            raise BenchError(f"leg controller fault during a move ({legs}); stopped")
        return r

    def hold_here(self) -> Reading:
        """First references: where the joints are now (no jump as the servos wake)."""
        r = self.read()
        self.allowed_faults = r.leg_faults.copy()
        self.refs = np.clip(r.joint_us, sp.PULSE_MIN_US, sp.PULSE_MAX_US)
        self.s.set_refs(self._wire(self.refs))
        return r

    def _wire(self, joint_us: np.ndarray) -> np.ndarray:
        """Joint references -> what is sent, clamped so that ref + offset stays in limits."""
        lo, hi = self.cal.ref_limits_us()
        return np.clip(np.rint(joint_us), np.ceil(lo), np.floor(hi))

    def move(self, target_us, speed: float = SLOW_US_PER_S) -> Reading:
        """Ramp every servo to `target_us` at `speed` us/s (wall time), then wait until the
        readings settle."""
        target = np.asarray(target_us, dtype=float)
        last = time.monotonic()
        while np.any(np.abs(target - self.refs) > 1e-9):
            now = time.monotonic()
            step = speed * min(max(now - last, FRAME_S), MAX_STEP_S)
            last = now
            self.refs = self.refs + np.clip(target - self.refs, -step, step)
            self._frame()
        return self.settle()

    def settle(self) -> Reading:
        """Hold the references (re-sent every frame) until the readings stop changing."""
        t0 = time.monotonic()
        recent = [self._frame()]
        while time.monotonic() - t0 < SETTLE_MAX_S:
            recent = [*recent[-STILL_FRAMES:], self._frame()]
            spread = np.ptp([r.joint_us for r in recent], axis=0).max()
            if len(recent) > STILL_FRAMES and spread <= STILL_US:
                if time.monotonic() - t0 >= SETTLE_MIN_S:
                    break
        return recent[-1]

    def _frame(self) -> Reading:
        t0 = time.monotonic()
        self.s.set_refs(self._wire(self.refs))
        r = self._checked(self.read())
        time.sleep(max(0.0, FRAME_S - (time.monotonic() - t0)))
        return r

    def mean_reading(self, frames: int = 3) -> Reading:
        """The mean joint pulse widths (and tilt) over a few frames, holding still."""
        rs = [self._frame() for _ in range(frames)]
        r = rs[-1]
        r.joint_us = np.mean([x.joint_us for x in rs], axis=0)
        r.roll = float(np.mean([x.roll for x in rs]))
        r.pitch = float(np.mean([x.pitch for x in rs]))
        return r

    def hold(self) -> None:
        """Leave the robot holding its last references (HOLD, best effort)."""
        self.s.request(lambda seq: sp.Hold(seq=seq))
