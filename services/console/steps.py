"""Short-step commands: a direction, a number of steps and a gait become a timed velocity.

A step is one gait cycle (every leg lifts and lands once), so `steps` cycles of the gait's
period at the direction's velocity, then zero: the gait brings its feet home and stands.
The velocity is a fraction (`speed`) of what the gait walks comfortably in that direction;
the stride limiter clamps the same way in the prediction and on the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ragno.gait import GAITS, GaitSettings

# m/s a gait is commanded at full `speed` (below the top speeds in README.md: a short step
# is a careful move, and the limiter's clamp would make the prediction's job easier).
GAIT_SPEED = {"tripod": 0.12, "ripple": 0.07, "wave": 0.03}
TURN_RATE = {"tripod": 0.5, "ripple": 0.3, "wave": 0.15}  # rad/s at full speed
_DIAG = 1 / math.sqrt(2)
# unit body twist (vx, vy, wz) of each direction the operator can choose
DIRECTIONS = {
    "forward": (1.0, 0.0, 0.0),
    "back": (-1.0, 0.0, 0.0),
    "left": (0.0, 1.0, 0.0),
    "right": (0.0, -1.0, 0.0),
    "forward-left": (_DIAG, _DIAG, 0.0),
    "forward-right": (_DIAG, -_DIAG, 0.0),
    "back-left": (-_DIAG, _DIAG, 0.0),
    "back-right": (-_DIAG, -_DIAG, 0.0),
    "turn-left": (0.0, 0.0, 1.0),
    "turn-right": (0.0, 0.0, -1.0),
}
MAX_STEPS = 10
SETTLE_S = 3.0  # s after the velocity drops to zero that the prediction runs at most
STILL_S = 0.4  # s without stepping that count as stood


class StepError(ValueError):
    """A short-step request that cannot be executed (the message says which field)."""


@dataclass(frozen=True)
class ShortStep:
    direction: str
    steps: int
    gait: str
    speed: float = 1.0  # fraction of GAIT_SPEED / TURN_RATE

    def velocity(self) -> tuple[float, float, float]:
        ux, uy, uw = DIRECTIONS[self.direction]
        v, w = GAIT_SPEED[self.gait] * self.speed, TURN_RATE[self.gait] * self.speed
        return (ux * v, uy * v, uw * w)

    def duration(self, settings: GaitSettings) -> float:
        """s the velocity is held: `steps` cycles of the gait."""
        return self.steps * settings.period(self.gait)

    def describe(self) -> str:
        return f"{self.steps} {self.gait} step(s) {self.direction} at {self.speed:.0%}"


def parse_step(data: dict) -> ShortStep:
    """A ShortStep from the page's JSON (StepError naming the bad field)."""
    if not isinstance(data, dict):
        raise StepError("a short step is an object {direction, steps, gait, speed}")
    direction = data.get("direction")
    if direction not in DIRECTIONS:
        raise StepError(f"direction {direction!r}: one of {', '.join(DIRECTIONS)}")
    gait = data.get("gait")
    if gait not in GAITS:
        raise StepError(f"gait {gait!r}: one of {', '.join(GAITS)}")
    steps = data.get("steps")
    if not isinstance(steps, int) or isinstance(steps, bool) or not 1 <= steps <= MAX_STEPS:
        raise StepError(f"steps {steps!r}: a whole number from 1 to {MAX_STEPS}")
    speed = data.get("speed", 1.0)
    if not isinstance(speed, (int, float)) or isinstance(speed, bool):
        raise StepError(f"speed {speed!r}: a number from 0.1 to 1")
    if not (0.1 <= float(speed) <= 1.0):
        raise StepError(f"speed {speed!r}: a number from 0.1 to 1")
    return ShortStep(direction, steps, gait, float(speed))


def pose_error(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple:
    """(distance m, heading difference rad) between two (x, y, yaw) poses."""
    dyaw = math.atan2(math.sin(a[2] - b[2]), math.cos(a[2] - b[2]))
    return math.hypot(a[0] - b[0], a[1] - b[1]), dyaw
