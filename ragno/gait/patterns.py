"""Gait patterns: each leg's phase offset and the duty factor range of tripod, ripple and wave.

A pattern runs on one global phase Phi (cycles, growing by dt / cycle_period). Leg i
touches down when Phi = offset[i] (mod 1), stays in stance for `duty` of a cycle and
swings for the rest: its own phase is theta_i = frac(Phi - offset[i]), stance for
theta < duty. The offsets below are the swing windows the paper describes: tripod — the
two tripods of `ragno.robot.TRIPODS` alternate (three feet always down); wave — one leg
at a time, back to front on the right, then on the left (`WAVE_ORDER`: five feet down,
six beats a cycle); ripple — each side runs a three-beat wave, the sides half a cycle
apart (four feet down, never two neighbours in the air).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ragno.msgs import GaitType
from ragno.robot.geometry import ADJACENT_LEGS, TRIPODS, WAVE_ORDER

N_LEGS = 6
# Neighbours for the "never lift two neighbours together" rule: the same-side pairs of
# ragno.robot.geometry plus the front, middle and rear cross pairs. Every tripod splits each pair.
NEIGHBOURS: tuple[tuple[int, int], ...] = tuple(ADJACENT_LEGS) + ((0, 3), (1, 4), (2, 5))


@dataclass(frozen=True)
class GaitPattern:
    """One gait: touchdown phase offset per leg and the duty factors it allows."""

    name: str
    gait_type: int  # ragno.msgs.GaitType value
    offsets: tuple[float, ...]  # touchdown phase of each leg, [0, 1)
    duty: float  # default duty factor (stance fraction)
    duty_min: float  # below this two legs of a beat overlap
    duty_max: float
    min_support: int  # feet down at every instant (steady state)
    period: float  # default cycle period, s

    @property
    def max_swing(self) -> int:
        return N_LEGS - self.min_support

    def leg_phase(self, phi: float, shift: float = 0.0) -> np.ndarray:
        """(6,) each leg's phase in its own cycle, 0 = touchdown."""
        return np.mod(phi - shift - np.asarray(self.offsets), 1.0)

    def stance(self, phi: float, duty: float | None = None, shift: float = 0.0) -> np.ndarray:
        """(6,) bool: the legs this pattern has on the ground at global phase phi."""
        return self.leg_phase(phi, shift) < (self.duty if duty is None else duty)

    def check_duty(self, duty: float) -> None:
        if not self.duty_min - 1e-9 <= duty <= self.duty_max + 1e-9:
            raise ValueError(
                f"{self.name} duty factor {duty:.3f} is outside "
                f"[{self.duty_min:.3f}, {self.duty_max:.3f}] (below the minimum "
                f"fewer than {self.min_support} feet would be down)"
            )


def _tripod_offsets() -> tuple[float, ...]:
    off = [0.0] * N_LEGS
    for leg in TRIPODS[0]:
        off[leg] = 0.5  # swings in [0, 0.5), touches down at 0.5
    for leg in TRIPODS[1]:
        off[leg] = 0.0  # swings in [0.5, 1)
    return tuple(off)


def _wave_offsets() -> tuple[float, ...]:
    off = [0.0] * N_LEGS
    for beat, leg in enumerate(WAVE_ORDER):
        off[leg] = ((beat + 1) / 6.0) % 1.0  # swings in beat k: [k/6, (k+1)/6)
    return tuple(off)


def _ripple_offsets() -> tuple[float, ...]:
    # Swing windows (thirds): left lr, lm, lf; right rr, rm, rf half a cycle later.
    start = {2: 0.0, 1: 1 / 3, 0: 2 / 3, 5: 0.5, 4: 5 / 6, 3: 1 / 6}
    return tuple(((start[i] + 1 / 3) % 1.0) for i in range(N_LEGS))


TRIPOD = GaitPattern("tripod", GaitType.GAIT_TRIPOD, _tripod_offsets(), 0.5, 0.5, 0.75, 3, 0.8)
RIPPLE = GaitPattern("ripple", GaitType.GAIT_RIPPLE, _ripple_offsets(), 2 / 3, 2 / 3, 0.85, 4, 1.2)
WAVE = GaitPattern("wave", GaitType.GAIT_WAVE, _wave_offsets(), 5 / 6, 5 / 6, 0.95, 5, 2.4)

PATTERNS: dict[str, GaitPattern] = {p.name: p for p in (TRIPOD, RIPPLE, WAVE)}
BY_TYPE: dict[int, GaitPattern] = {p.gait_type: p for p in PATTERNS.values()}


def pattern(name_or_type: str | int) -> GaitPattern:
    """A pattern by name (tripod, ripple, wave) or ragno.msgs.GaitType value."""
    if isinstance(name_or_type, str):
        try:
            return PATTERNS[name_or_type]
        except KeyError:
            raise ValueError(
                f"unknown gait {name_or_type!r}; known: {', '.join(PATTERNS)}"
            ) from None
    try:
        return BY_TYPE[int(name_or_type)]
    except KeyError:
        raise ValueError(f"unknown gait type {name_or_type}") from None


def min_feet_down(p: GaitPattern, duty: float | None = None, samples: int = 720) -> int:
    """Fewest feet the pattern has down over a cycle (sampled)."""
    phis = (np.arange(samples) + 0.5) / samples
    return int(min(p.stance(phi, duty).sum() for phi in phis))
