"""Mounting faults a bring-up must find, put into the simulated robot: horn offsets, reversed
servos (mechanics, here), swapped chip selects and dead leg controllers (wiring, the harness).

A servo horn mounted `h` us off neutral puts the joint where a pulse `h` us shorter would
put a true one: joint = angle(w - h); the master's configured offset `+h` undoes it. A
reversed servo turns the other way about neutral: w -> 2 * 1500 - w. The potentiometers
sit on the joints (they read the joint, not the servo), so both faults show in their
readings: that is what `ragno doctor` and `ragno calibrate` look at.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ragno.config import ConfigError
from ragno.robot import kinematics

N_SERVOS, N_LEGS = 18, 6
# The injectable horn error: a horn is off by at most one spline tooth or so.
MAX_HORN_OFFSET_US = 200.0


@dataclass(frozen=True)
class Faults:
    """What is wrong with this robot (nothing by default)."""

    horn_offsets_us: np.ndarray  # (18,) us
    reversed: np.ndarray  # (18,) bool
    swap_cs: tuple[int, int] | None = None
    dead_legs: tuple[int, ...] = ()

    @classmethod
    def none(cls) -> Faults:
        return cls(np.zeros(N_SERVOS), np.zeros(N_SERVOS, dtype=bool))

    @classmethod
    def from_settings(cls, horn_offsets_us, reversed_servos, swap_cs, dead_legs) -> Faults:
        """From the hil settings' lists; ConfigError naming the setting when one is wrong."""
        horn = np.zeros(N_SERVOS)
        if len(horn_offsets_us) not in (0, N_SERVOS):
            raise ConfigError(
                f"horn_offsets_us: {N_SERVOS} values (servo 3*leg+joint) or none, "
                f"got {len(horn_offsets_us)}"
            )
        if len(horn_offsets_us):
            horn = np.asarray(horn_offsets_us, dtype=float)
            if np.any(np.abs(horn) > MAX_HORN_OFFSET_US):
                raise ConfigError(f"horn_offsets_us: each within +-{MAX_HORN_OFFSET_US:g} us")
        rev = np.zeros(N_SERVOS, dtype=bool)
        for s in reversed_servos:
            if not 0 <= int(s) < N_SERVOS:
                raise ConfigError(f"reversed_servos: {s} is not a servo 0..{N_SERVOS - 1}")
            rev[int(s)] = True
        swap = None
        if swap_cs:
            if len(swap_cs) != 2 or len(set(swap_cs)) != 2:
                raise ConfigError("swap_cs: two different legs, e.g. 0,3")
            swap = (int(swap_cs[0]), int(swap_cs[1]))
        for leg in [*(swap or ()), *dead_legs]:
            if not 0 <= int(leg) < N_LEGS:
                raise ConfigError(f"swap_cs / dead_legs: {leg} is not a leg 0..{N_LEGS - 1}")
        return cls(horn, rev, swap, tuple(int(x) for x in dead_legs))

    @property
    def any(self) -> bool:
        return bool(
            np.any(self.horn_offsets_us) or np.any(self.reversed) or self.swap_cs or self.dead_legs
        )

    def joint_pulses(self, widths_us) -> np.ndarray:
        """The pulse widths a true servo would need to put each joint where this one does
        (0 stays 0: no pulse)."""
        w = np.asarray(widths_us, dtype=float)
        mech = np.where(self.reversed, 2 * kinematics.PULSE_NEUTRAL_US - w, w)
        return np.where(w > 0, mech - self.horn_offsets_us, 0.0)
