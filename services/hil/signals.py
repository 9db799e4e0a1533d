"""Physical quantities -> the voltages the firmware's ADCs see, and pulses -> servo targets.

The sensor models are the bridge's (`ragno/link/convert.py`, whose defaults are the
sim's), inverted: whatever the firmware measures here, the bridge turns back into the
same angles and rates. The ADCs run on AVCC = `SUPPLY_MV` (declared in the firmware's
.mmcu section); simavr truncates mV * 1023 / AVCC, so each voltage carries half a count
of offset to make that a rounding.
"""

from __future__ import annotations

import numpy as np

from ragno.link import convert
from ragno.robot import kinematics

SUPPLY_MV = 5000.0
ADC_FULL = 1023.0
GRAVITY = convert.GRAVITY


def counts_to_mv(counts) -> np.ndarray:
    c = np.clip(np.asarray(counts, dtype=float), 0.0, ADC_FULL)
    return np.minimum((c + 0.5) * SUPPLY_MV / ADC_FULL, SUPPLY_MV)


def pots_mv(q18, cal: convert.Calibration | None = None) -> np.ndarray:
    """Potentiometer voltages (18) for joint angles (rad): the raw servo position."""
    return counts_to_mv(convert.angles_to_pots(q18, cal or convert.Calibration()))


def accel_mv(ax: float, ay: float, cal: convert.Calibration | None = None) -> tuple[float, float]:
    """Accelerometer x / y voltages for specific forces (m/s², body frame)."""
    cal = cal or convert.Calibration()
    c = cal.accel_zero + np.array([ax, ay]) / GRAVITY * cal.accel_counts_per_g
    x, y = counts_to_mv(c)
    return float(x), float(y)


def gyro_mv(wz: float, cal: convert.Calibration | None = None) -> float:
    """Yaw-rate gyro voltage for an angular rate (rad/s, incl. the sensor's bias)."""
    cal = cal or convert.Calibration()
    return float(counts_to_mv(cal.gyro_zero + wz * cal.gyro_counts_per_rad_s))


def pulses_to_angles(widths_us) -> tuple[np.ndarray, np.ndarray]:
    """(targets in rad, has_pulse) from measured widths; silent servos get nan."""
    w = np.asarray(widths_us, dtype=float)
    on = w > 0
    q = np.where(on, kinematics.pulses_us_to_angles(np.where(on, w, 1500.0)), np.nan)
    return q, on
