"""A scripted open-loop tripod walk in joint space: the stand-in gait of sim tests and benches."""

from __future__ import annotations

import math

import numpy as np

from ragno.msgs import JointCommand
from ragno.robot import kinematics
from ragno.robot.geometry import TRIPODS, neutral_stance

_STANCE = neutral_stance()


def tripod_feet(
    t: float, vx: float = 0.05, period: float = 1.0, step_height: float = 0.025, ramp: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """(foot points (6, 3) in the body frame, swing mask (6,)) of a tripod walk at time t.

    Each tripod is half the cycle in stance (feet sweep back at vx) and half in swing
    (forward again on a sine arc). The speed ramps up over `ramp` s from the stance.
    """
    scale = min(1.0, t / ramp) if ramp > 0 else 1.0
    stride = vx * period / 2 * scale  # stance lasts half the cycle
    feet = _STANCE.copy()
    swing = np.zeros(6, dtype=bool)
    for g, legs in enumerate(TRIPODS):
        ph = ((t / period) + 0.5 * g) % 1.0
        if ph < 0.5:  # stance: from +stride/2 to -stride/2
            s = ph / 0.5
            dx, dz = stride * (0.5 - s), 0.0
        else:  # swing: back to the front, lifted
            s = (ph - 0.5) / 0.5
            dx, dz = stride * (s - 0.5), step_height * math.sin(math.pi * s) * scale
            swing[list(legs)] = True
        for leg in legs:
            feet[leg, 0] += dx
            feet[leg, 2] += dz
    return feet, swing


def tripod_command(t: float, tick: int = 0, **kw) -> JointCommand:
    """The JointCommand of the scripted walk at time t (answering lockstep `tick`)."""
    feet, _ = tripod_feet(t, **kw)
    q = kinematics.joints_from_feet_body(feet)
    return JointCommand(
        position=np.clip(
            q, kinematics.JOINT_LIMITS_18[:, 0], kinematics.JOINT_LIMITS_18[:, 1]
        ).tolist(),
        tick=tick,
    )
