"""The bridge's MEASUREMENT -> state/joints, state/contacts, state/imu, as the sim has them."""

from __future__ import annotations

import numpy as np

from ragno.link import convert
from ragno.link import protocol as sp
from ragno.msgs import FootContacts, Imu, JointState

# Finite differences of pot readings (a count is about 0.13 deg) are noisy: each velocity
# is this much of the previous one plus the rest of the new difference.
VELOCITY_SMOOTHING = 0.5
# JointState.error_flags: firmware Errors in bits 0-7, leg faults from bit 8, Status from 16.
LEG_FAULT_BIT, STATUS_SHIFT = 8, 16


def error_flags(m: sp.Frame) -> int:
    leg_faults = sum(1 << (LEG_FAULT_BIT + i) for i, f in enumerate(m.leg_faults) if f)
    return int(m.errors) | leg_faults | int(m.status) << STATUS_SHIFT


class StateReader:
    """Converts measurements, keeping what spans them: the velocity filter, the gyro bias."""

    def __init__(self, gyro_bias_samples: int):
        self.gyro_bias = convert.GyroBias(gyro_bias_samples)
        self._q_prev: np.ndarray | None = None
        self._t_prev = 0.0
        self._vel = np.zeros(sp.NUM_SERVOS)

    def reset(self) -> None:
        """A new connection: the robot may have moved or rebooted meanwhile."""
        self.gyro_bias.reset()
        self._q_prev = None

    def joints(
        self, m: sp.Frame, stamp: float, cal: convert.Calibration, command_seq: int, rejected: int
    ) -> JointState:
        q = convert.pots_to_angles(m.pots, cal)
        if self._q_prev is not None and stamp > self._t_prev:
            step = (1 - VELOCITY_SMOOTHING) * (q - self._q_prev) / (stamp - self._t_prev)
            self._vel = VELOCITY_SMOOTHING * self._vel + step
        # Readings of one stamp (sim clock: one per tick) keep the first as the reference.
        if self._q_prev is None or stamp > self._t_prev:
            self._q_prev, self._t_prev = q, stamp
        return JointState(
            position=q.tolist(),
            velocity=self._vel.tolist(),
            blocked=list(m.blocked),
            # The firmware's own command watchdog (only servo orders re-arm it, so it trips
            # when the controller dies even though the bridge keeps polling). No host-side
            # estimate: it would report a trip the robot never had, and hide whether it had.
            watchdog_tripped=bool(m.status & sp.Status.WATCHDOG),
            error_flags=error_flags(m),
            command_seq=command_seq,
            commands_rejected=rejected,
        )

    @staticmethod
    def contacts(m: sp.Frame) -> FootContacts:
        return FootContacts(contact=list(m.foot_switches))

    def imu(self, m: sp.Frame, cal: convert.Calibration) -> Imu:
        ax, ay = convert.accel_to_si(m.accel_x, m.accel_y, cal)
        roll, pitch = convert.inclination(ax, ay)
        raw_rate = convert.gyro_to_si(m.gyro, cal)
        self.gyro_bias.update(raw_rate)
        return Imu(
            accel_x=ax, accel_y=ay, gyro_z=raw_rate - self.gyro_bias.bias, roll=roll, pitch=pitch
        )
