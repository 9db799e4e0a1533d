"""Robot units <-> serial frame units: angles <-> pulses, pots -> radians, accel/gyro ADC -> SI.

Every angle <-> pulse conversion goes through `ragno.robot.kinematics` (angles_to_pulses_us /
pulses_us_to_angles, the only conversion). The sensors are modelled as follows (the
defaults are those of `ragno/twin/sensors.py`; a calibration file replaces them per
robot, see docs/bridge.md):

* potentiometer i reads the *raw* servo position linearly: ADC counts c map to an
  equivalent pulse width ``pot_center_us + (c - pot_center[i]) * pot_us_per_count[i]``;
  the joint angle is that pulse width minus the servo's calibration offset, through
  `pulses_us_to_angles`. Default: 0..1023 spans 900..2100 us (the servo range, like
  the sim), so one count is 1.17 us = 0.132 deg.
* accelerometer: ``a = (c - accel_zero) / accel_counts_per_g * g`` (specific force,
  body x / y); roll and pitch as a 2-axis inclinometer infers them:
  ``pitch = asin(-ax/g)``, ``roll = asin(ay / (g cos pitch))`` (the sim's formula).
* gyro: ``w = (c - gyro_zero) / gyro_counts_per_rad_s - bias``; the bias may be
  estimated at start-up while the robot stands still (`GyroBias`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ragno.config import load_yaml_mapping
from ragno.link import protocol as sp
from ragno.msgs import JointCommand, LegMode
from ragno.robot import kinematics

GRAVITY = 9.81
N_SERVOS = sp.NUM_SERVOS
N_LEGS = sp.NUM_LEGS
POT_CENTER_US = 1500.0
# Defaults: pots over the servo range (as the sim), a +-2.5 g accelerometer at 200 counts
# per g centred on mid-scale, and an ADXRS150-class gyro (12.5 mV/(deg/s) into a 5 V
# 10-bit ADC: 2.56 counts per deg/s).
DEFAULT_POT_US_PER_COUNT = (kinematics.PULSE_MAX_US - kinematics.PULSE_MIN_US) / sp.ADC_MAX
DEFAULT_POT_CENTER = sp.ADC_MAX / 2.0
DEFAULT_ACCEL_ZERO = sp.ADC_MAX / 2.0
DEFAULT_ACCEL_COUNTS_PER_G = 200.0
DEFAULT_GYRO_ZERO = sp.ADC_MAX / 2.0
DEFAULT_GYRO_COUNTS_PER_RAD_S = 12.5e-3 / (5.0 / 1024) * 180.0 / math.pi

_LEG_MODE_TO_REFLEX = {
    LegMode.LEG_MODE_STANCE: sp.ReflexMode.STANCE,
    LegMode.LEG_MODE_SWING: sp.ReflexMode.SWING,
    LegMode.LEG_MODE_RELEASE: sp.ReflexMode.RELEASE,
}


class ConversionError(ValueError):
    """A command or calibration that cannot become a valid frame (nothing is sent)."""


def _vec(
    doc: dict,
    key: str,
    default: float,
    n: int,
    where: str,
    lo: float | None = None,
    hi: float | None = None,
) -> np.ndarray:
    raw = doc.pop(key, default)
    arr = np.asarray([raw] * n if np.isscalar(raw) else raw, dtype=float)
    if arr.shape != (n,):
        raise ConversionError(f"{where}: {key} needs 1 or {n} values, got {np.size(raw)}")
    if not np.all(np.isfinite(arr)):
        raise ConversionError(f"{where}: {key} has a non-finite value")
    if (lo is not None and np.any(arr < lo)) or (hi is not None and np.any(arr > hi)):
        raise ConversionError(f"{where}: {key} must lie in {lo}..{hi}")
    return arr


@dataclass
class Calibration:
    """One robot's calibration: servo offsets and limits (pushed as CONFIG) and sensor models."""

    offsets_us: np.ndarray = field(default_factory=lambda: np.zeros(N_SERVOS))
    min_us: np.ndarray = field(default_factory=lambda: np.full(N_SERVOS, sp.PULSE_MIN_US, float))
    max_us: np.ndarray = field(default_factory=lambda: np.full(N_SERVOS, sp.PULSE_MAX_US, float))
    pot_center: np.ndarray = field(default_factory=lambda: np.full(N_SERVOS, DEFAULT_POT_CENTER))
    pot_us_per_count: np.ndarray = field(
        default_factory=lambda: np.full(N_SERVOS, DEFAULT_POT_US_PER_COUNT)
    )
    accel_zero: np.ndarray = field(default_factory=lambda: np.full(2, DEFAULT_ACCEL_ZERO))
    accel_counts_per_g: np.ndarray = field(
        default_factory=lambda: np.full(2, DEFAULT_ACCEL_COUNTS_PER_G)
    )
    gyro_zero: float = DEFAULT_GYRO_ZERO
    gyro_counts_per_rad_s: float = DEFAULT_GYRO_COUNTS_PER_RAD_S

    @classmethod
    def load(cls, path: str | Path | None) -> Calibration:
        """From a YAML file (every key optional, scalars broadcast); None -> the defaults."""
        if path is None:
            return cls()
        p = Path(path)
        doc = load_yaml_mapping(p, "calibration file", ConversionError)
        doc, w = dict(doc), str(p)
        cal = cls(
            offsets_us=_vec(doc, "offsets_us", 0, N_SERVOS, w, -400, 400),
            min_us=_vec(doc, "min_us", sp.PULSE_MIN_US, N_SERVOS, w, 500, 2500),
            max_us=_vec(doc, "max_us", sp.PULSE_MAX_US, N_SERVOS, w, 500, 2500),
            pot_center=_vec(doc, "pot_center", DEFAULT_POT_CENTER, N_SERVOS, w, 0, sp.ADC_MAX),
            pot_us_per_count=_vec(doc, "pot_us_per_count", DEFAULT_POT_US_PER_COUNT, N_SERVOS, w),
            accel_zero=_vec(doc, "accel_zero", DEFAULT_ACCEL_ZERO, 2, w, 0, sp.ADC_MAX),
            accel_counts_per_g=_vec(doc, "accel_counts_per_g", DEFAULT_ACCEL_COUNTS_PER_G, 2, w),
            gyro_zero=float(_vec(doc, "gyro_zero", DEFAULT_GYRO_ZERO, 1, w, 0, sp.ADC_MAX)[0]),
            gyro_counts_per_rad_s=float(
                _vec(doc, "gyro_counts_per_rad_s", DEFAULT_GYRO_COUNTS_PER_RAD_S, 1, w)[0]
            ),
        )
        if doc:
            raise ConversionError(f"calibration file {p}: unknown keys {', '.join(doc)}")
        if (
            np.any(cal.pot_us_per_count == 0)
            or np.any(cal.accel_counts_per_g == 0)
            or cal.gyro_counts_per_rad_s == 0
        ):
            raise ConversionError(f"calibration file {p}: a scale factor is zero")
        if np.any(cal.min_us > cal.max_us):
            raise ConversionError(f"calibration file {p}: min_us > max_us for a servo")
        return cal

    def config_frame(self, watchdog_ms: int, seq: int = 0) -> sp.Frame:
        """The CONFIG frame that sets this calibration on the master (ProtocolError if invalid)."""
        return sp.Config(
            offsets_us=[int(round(v)) for v in self.offsets_us],
            min_us=[int(round(v)) for v in self.min_us],
            max_us=[int(round(v)) for v in self.max_us],
            watchdog_ms=int(watchdog_ms),
            seq=seq,
        )

    def ref_limits_us(self) -> tuple[np.ndarray, np.ndarray]:
        """Reference range per servo such that ref + offset stays within [min_us, max_us]
        and the reference itself within the servo's pulse range."""
        lo = np.maximum(self.min_us - self.offsets_us, kinematics.PULSE_MIN_US)
        hi = np.minimum(self.max_us - self.offsets_us, kinematics.PULSE_MAX_US)
        return lo, np.maximum(lo, hi)


# ------------------------------------------------------------------------ commands
def command_to_refs(cmd: JointCommand, cal: Calibration) -> tuple[list[int], list]:
    """(18 pulse widths in us, 6 ReflexModes) for a SET_REFS; ConversionError if impossible.

    The codec has checked the message already; this refuses again what would make a bad
    frame (NaN, wrong lengths, unknown modes) and clamps to the configured limits so that
    the master never has to.
    """
    q = np.asarray(cmd.position, dtype=float)
    if q.shape != (N_SERVOS,):
        raise ConversionError(f"position has {q.size} values, expected {N_SERVOS}")
    if not np.all(np.isfinite(q)):
        raise ConversionError("position has a non-finite value")
    us = kinematics.angles_to_pulses_us(q)
    lo, hi = cal.ref_limits_us()
    us = np.clip(np.rint(us), np.ceil(lo), np.floor(hi))
    modes = list(cmd.mode) or [LegMode.LEG_MODE_STANCE] * N_LEGS
    if len(modes) != N_LEGS:
        raise ConversionError(f"mode has {len(modes)} values, expected {N_LEGS}")
    try:
        rmodes = [_LEG_MODE_TO_REFLEX[m] for m in modes]
    except KeyError as exc:
        raise ConversionError(f"mode {exc.args[0]} is not a LegMode") from None
    return [int(v) for v in us], rmodes


# ------------------------------------------------------------------------- sensors
def pots_to_angles(pots, cal: Calibration) -> np.ndarray:
    """(18,) ADC counts -> (18,) joint angles, rad."""
    c = np.asarray(pots, dtype=float)
    raw_us = POT_CENTER_US + (c - cal.pot_center) * cal.pot_us_per_count
    return kinematics.pulses_us_to_angles(raw_us - cal.offsets_us)


def angles_to_pots(q, cal: Calibration) -> np.ndarray:
    """The inverse (for tests and fixtures): (18,) rad -> (18,) counts, unrounded."""
    raw_us = kinematics.angles_to_pulses_us(np.asarray(q, dtype=float)) + cal.offsets_us
    return cal.pot_center + (raw_us - POT_CENTER_US) / cal.pot_us_per_count


def accel_to_si(raw_x: int, raw_y: int, cal: Calibration) -> tuple[float, float]:
    """Accelerometer ADC counts -> specific force along body x and y, m/s^2."""
    ax = (raw_x - cal.accel_zero[0]) / cal.accel_counts_per_g[0] * GRAVITY
    ay = (raw_y - cal.accel_zero[1]) / cal.accel_counts_per_g[1] * GRAVITY
    return float(ax), float(ay)


def inclination(ax: float, ay: float) -> tuple[float, float]:
    """(roll, pitch) rad from the 2-axis specific force, as the sim's inclinometer."""
    pitch = math.asin(max(-1.0, min(1.0, -ax / GRAVITY)))
    roll = math.asin(max(-1.0, min(1.0, ay / (GRAVITY * max(math.cos(pitch), 1e-6)))))
    return roll, pitch


def gyro_to_si(raw: int, cal: Calibration, bias: float = 0.0) -> float:
    """Gyro ADC counts -> yaw rate, rad/s, minus an estimated bias (rad/s)."""
    return float((raw - cal.gyro_zero) / cal.gyro_counts_per_rad_s - bias)


class GyroBias:
    """Mean gyro rate over the first `n` readings (robot standing still), then fixed."""

    def __init__(self, n: int):
        self.n, self._sum, self._count = n, 0.0, 0
        self.bias = 0.0

    @property
    def done(self) -> bool:
        return self._count >= self.n

    def update(self, rate: float) -> None:
        if self.done:
            return
        self._sum += rate
        self._count += 1
        self.bias = self._sum / self._count

    def reset(self) -> None:
        self._sum, self._count, self.bias = 0.0, 0, 0.0
