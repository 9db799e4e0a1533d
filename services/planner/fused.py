"""The fused pose carried on: vision's state/pose (a camera frame's, late) moved by odometry.

Vision publishes the pose fused from the legs, the gyro and the visual odometry once a
camera frame (10 Hz), a few ticks after the frame's time. The planner needs a pose every
tick: it keeps the correction that maps the gait's odometry onto the latest fused pose
(a rigid 2-D transform, from the odometry of the fused pose's own stamp) and applies it
to each new odometry pose. The correction changes only with a fused pose stamped up to
the tick's cutoff (in lockstep a fixed lag behind the tick), so a lockstep run repeats.
"""

from __future__ import annotations

import math
from collections import deque

MATCH_S = 0.011  # s: an odometry pose this near a fused pose's stamp is of the same tick
KEEP_S = 3.0  # s of odometry kept to find the one of a fused pose's stamp


class FusedPose:
    """Odometry in, corrected by the latest usable fused pose (module doc)."""

    def __init__(self):
        self._odom: deque[tuple[float, float, float, float]] = deque()
        self._fused: list[tuple[float, float, float, float]] = []
        self.correction = (0.0, 0.0, 0.0)  # (tx, ty, dyaw): fused = R(dyaw) odom + t
        self.used = 0  # fused poses applied
        self.latest = -math.inf  # stamp of the latest fused pose received

    def on_fused(self, t: float, x: float, y: float, yaw: float) -> None:
        self._fused.append((t, x, y, yaw))
        self.latest = max(self.latest, t)

    def on_odometry(self, t: float, x: float, y: float, yaw: float) -> None:
        if self._odom and t < self._odom[-1][0] - 1.0:
            self._odom.clear()  # the robot's clock restarted
        self._odom.append((t, x, y, yaw))
        while self._odom and self._odom[0][0] < t - KEEP_S:
            self._odom.popleft()

    def update(self, cutoff: float) -> None:
        """Take the fused poses stamped up to `cutoff`, in stamp order."""
        due = sorted(f for f in self._fused if f[0] <= cutoff)
        self._fused = [f for f in self._fused if f[0] > cutoff]
        for t, fx, fy, fyaw in due:
            odom = self._odometry_at(t)
            if odom is None:
                continue
            _, ox, oy, oyaw = odom
            d = fyaw - oyaw
            c, s = math.cos(d), math.sin(d)
            self.correction = (fx - (c * ox - s * oy), fy - (s * ox + c * oy), d)
            self.used += 1

    def apply(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        tx, ty, d = self.correction
        c, s = math.cos(d), math.sin(d)
        return tx + c * x - s * y, ty + s * x + c * y, yaw + d

    def _odometry_at(self, t: float):
        best = min(self._odom, key=lambda o: abs(o[0] - t), default=None)
        return best if best is not None and abs(best[0] - t) <= MATCH_S else None
