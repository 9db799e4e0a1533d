"""Odometry: the body's planar pose from the stance feet's measured motion and the gyro.

Stance feet stay put on the ground, so the body moved by the inverse of their rigid
motion in the body frame (`ragno.robot.motion.planar_motion_from_feet`, the paper's
"the tip moves right, so the platform moves left"). Yaw comes from the integrated gyro when
there is one (it does not slip), else from the same fit. Without joint state it falls
back to the commanded twist.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.robot.motion import planar_motion_from_feet


class Odometry:
    def __init__(self):
        self.x = self.y = self.yaw = 0.0
        self.vx = self.vy = self.wz = 0.0
        self._prev_feet: np.ndarray | None = None
        self._prev_stance: np.ndarray | None = None

    def update(
        self,
        dt: float,
        feet_b: np.ndarray | None,
        stance: np.ndarray,
        twist,
        yaw_gyro: float | None = None,
    ) -> None:
        """feet_b: measured feet (6, 3) body frame (None: none); stance: (6,) bool."""
        d = None
        if feet_b is not None and self._prev_feet is not None:
            both = stance & self._prev_stance
            if both.sum() >= 3:
                d = planar_motion_from_feet(self._prev_feet[both], feet_b[both])
        if d is None:
            vx, vy, wz = (float(v) for v in twist)
            d = np.array([vx * dt, vy * dt, wz * dt])
        dyaw = d[2]
        if yaw_gyro is not None:
            dyaw = (yaw_gyro - self.yaw + math.pi) % (2 * math.pi) - math.pi
        mid = self.yaw + 0.5 * dyaw
        c, s = math.cos(mid), math.sin(mid)
        dx, dy = c * d[0] - s * d[1], s * d[0] + c * d[1]
        self.x += dx
        self.y += dy
        self.yaw = (self.yaw + dyaw + math.pi) % (2 * math.pi) - math.pi
        if dt > 0:
            self.vx, self.vy, self.wz = dx / dt, dy / dt, dyaw / dt
        if feet_b is not None:
            self._prev_feet, self._prev_stance = np.array(feet_b), np.array(stance)
