"""HS-645MG servo model: torque-limited P loop, deadband, back-EMF, 50 Hz refresh, supply current.

Why this form (docs in services/sim/README.md): a hobby servo drives its DC motor with a
PWM duty u = clip(Kp·e, -1, 1) from the position error e between the pulse-width target
and its potentiometer. The motor gives τ = τ_stall·(u - ω/ω0) at the output shaft, so

  * the drive part  τ_stall·clip(Kp·(e - deadband(e)), -1, 1) is computed here, in
    Python, every physics step and written to a MuJoCo `motor` actuator;
  * the back-EMF part -(τ_stall/ω0)·ω is a viscous joint damping in the MJCF, which
    MuJoCo's implicitfast integrator treats implicitly (stable at 2 ms steps);
  * the rotor inertia seen through the gearbox is the joint armature.

With u = 1 the joint settles at ω0 = 5 rad/s with no load, and stalls at 0.9 N·m: the
HS-645MG data (0.20 s/60°, 9.6 kg·cm at 6 V). Targets are latched at the pulse refresh
(50 Hz), as a servo only learns a new position with each pulse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ragno.robot import kinematics


@dataclass(frozen=True)
class ServoParams:
    stall_torque: float = 0.9  # N·m at the output shaft (paper: "about 0.9 Nm")
    no_load_speed: float = 5.0  # rad/s (0.20 s/60° at 6 V)
    saturation_error: float = 0.05  # rad of error at which the drive is at full duty
    deadband_us: float = 8.0  # HS-645MG deadband width, in pulse microseconds
    refresh_hz: float = 50.0  # pulse refresh rate
    armature: float = 0.003  # kg·m²: rotor inertia × gear ratio² (~1e-7 × 170²)
    limit_margin: float = math.radians(3.0)  # mechanical stop beyond the pulse range
    # Supply current (per servo, at 6 V): idle 9 mA and no-load running 450 mA are
    # Hitec's figures; the stall current is not published, 2.5 A is a typical
    # measurement for this size of motor.
    idle_current: float = 0.009  # A, electronics of one servo
    no_load_current: float = 0.45  # A at full no-load speed (friction of motor + gears)
    stall_current: float = 2.5  # A at stall torque
    board_current: float = 0.25  # A: master + 6 leg controllers, radio, sensors

    @property
    def damping(self) -> float:
        """Back-EMF damping at the output shaft, N·m·s/rad."""
        return self.stall_torque / self.no_load_speed

    @property
    def deadband_rad(self) -> float:
        """Half the deadband as a joint angle (the error the loop ignores either way)."""
        return 0.5 * self.deadband_us * kinematics.RAD_PER_US

    @property
    def kp(self) -> float:
        """Drive torque per radian of error, N·m/rad (before saturation)."""
        return self.stall_torque / self.saturation_error


HS645MG = ServoParams()


class ServoBank:
    """The 18 servos' position loops (vectorised; called once per physics step)."""

    def __init__(self, params: ServoParams, n: int = 18):
        self.p = params
        self.commanded = np.zeros(n)  # the latest pulse target from the leg controller
        self.latched = np.zeros(n)  # what the servo last received (at a refresh)
        self.enabled = True  # False: no pulses (relax), the motors coast
        self._err = np.zeros(n)
        # The drive law clip(Kp·(e - clip(e, ±db)), ±τ) is piecewise linear in e: one
        # np.interp evaluates it (the physics loop calls this 500 times a second).
        db, kp, tau = params.deadband_rad, params.kp, params.stall_torque
        self._xp = np.array([-db - tau / kp, -db, db, db + tau / kp])
        self._fp = np.array([-tau, 0.0, 0.0, tau])

    @property
    def drive_law(self) -> tuple[np.ndarray, np.ndarray]:
        """(xp, fp): the drive torque is np.interp(target - q, xp, fp)."""
        return self._xp, self._fp

    def latch(self) -> None:
        """A refresh pulse: the servo takes the commanded target."""
        self.latched[:] = self.commanded

    def set_all(self, q) -> None:
        """Set commanded and latched at once (start-up, or a reflex freeze)."""
        self.commanded[:] = q
        self.latched[:] = q

    def drive(self, q: np.ndarray, out: np.ndarray) -> None:
        """Write the drive torque for joint angles q into `out` (the actuator ctrl)."""
        if not self.enabled:
            out[:] = 0.0
            return
        np.subtract(self.latched, q, out=self._err)
        out[:] = np.interp(self._err, self._xp, self._fp)

    def net_torque(self, drive_mean: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Output torque incl. back-EMF, from the mean drive torque and joint velocity."""
        return drive_mean - self.p.damping * velocity

    def supply_current(self, net_torque: np.ndarray, velocity: np.ndarray) -> float:
        """Estimated battery current, A (DC motor: current ∝ torque, plus friction).

        I = board + Σ [idle + |τ|·I_stall/τ_stall + I_noload·min(|ω|/ω0, 1)]; a relaxed
        servo draws only its idle current.
        """
        p = self.p
        n = len(net_torque)
        if not self.enabled:
            return p.board_current + n * p.idle_current
        per_torque = p.stall_current / p.stall_torque
        moving = np.minimum(np.abs(velocity) / p.no_load_speed, 1.0)
        return float(
            p.board_current
            + n * p.idle_current
            + per_torque * np.abs(net_torque).sum()
            + p.no_load_current * moving.sum()
        )
