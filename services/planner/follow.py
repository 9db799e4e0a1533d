"""Path following for an omnidirectional walker: pure pursuit, heading control, obstacle slowing."""

from __future__ import annotations

import math
from dataclasses import dataclass

AHEAD_RAD = math.radians(35)  # obstacles this far off the body's x axis slow the robot
# On the last approach the speed is APPROACH_GAIN * distance (so the goal is not
# overshot), but at least MIN_APPROACH_SPEED_M_S (so the robot gets there).
APPROACH_GAIN, MIN_APPROACH_SPEED_M_S = 1.5, 0.02


@dataclass
class FollowParams:
    max_speed: float = 0.12  # m/s
    max_yaw_rate: float = 0.6  # rad/s
    lookahead: float = 0.15  # m
    goal_tolerance: float = 0.03  # m
    yaw_gain: float = 1.5  # rad/s per rad of heading error
    face_path: bool = True  # turn to face the direction of travel (else keep heading)
    stop_distance: float = 0.12  # m: an obstacle this close ahead stops forward motion
    slow_distance: float = 0.40  # m: obstacles closer than this slow the robot


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class CommandHold:
    """The last command sent, kept while a new one stays within `tolerance` of it.

    Pure pursuit moves the command a little every tick (vy and wz follow the bearing to the
    lookahead point continuously). To the gait every new command is a new stride-limiter
    question (a whole walking cycle evaluated, ~5 ms, tens under load) where a repeated one
    is a cached answer; at 10 Hz that made the real-time gait late. The heading loop still
    closes: an error that grows past the tolerance sends the new command. A stop, and the
    first move from a stop, always go out as they are."""

    def __init__(self, tolerance: tuple[float, float, float] = (0.01, 0.01, 0.05)):
        self.tolerance = tolerance
        self.sent: tuple[float, float, float] | None = None
        self.held = 0  # commands replaced by the one sent before

    def __call__(self, cmd: tuple[float, float, float]) -> tuple[float, float, float]:
        last = self.sent
        stop = not any(cmd)
        if (
            last is not None
            and not stop
            and any(last)
            and all(abs(a - b) <= tol for a, b, tol in zip(cmd, last, self.tolerance, strict=True))
        ):
            self.held += 1
            return last
        self.sent = tuple(float(v) for v in cmd)
        return self.sent


def _along(a: tuple[float, float], b, x: float, y: float) -> float:
    """Where (x, y) projects on the segment a -> b: 0 at a, 1 at b (1 for a zero segment)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    n = dx * dx + dy * dy
    return 1.0 if n <= 1e-12 else ((x - a[0]) * dx + (y - a[1]) * dy) / n


def _off(a: tuple[float, float], b, x: float, y: float) -> float:
    """Distance from (x, y) to the segment a -> b."""
    t = min(max(_along(a, b, x, y), 0.0), 1.0)
    return math.hypot(x - a[0] - t * (b[0] - a[0]), y - a[1] - t * (b[1] - a[1]))


class PathFollower:
    """Turns a pose and a list of world waypoints into a body-frame velocity command."""

    def __init__(self, params: FollowParams):
        self.p = params
        self.waypoints: list[tuple[float, float, float]] = []
        self.index = 0
        self.done = True

    def set_path(self, waypoints: list[tuple[float, float, float]]) -> None:
        self.waypoints = list(waypoints)
        self.index = 0
        self.done = not self.waypoints
        self._leg_from: tuple[float, float] | None = None  # the robot where the path began

    def _target(self, x: float, y: float) -> tuple[float, float]:
        """The lookahead point: `lookahead` along the path from the robot's nearest point on
        its leg. (Aiming at the next corner once within the lookahead of it, as before, cut
        each corner by up to lookahead x sin(turn) — 0.12 m round a 52 deg corner, more than
        the clearance the route keeps; rounding it along the path cuts a fraction of that.)"""
        if self._leg_from is None:
            self._leg_from = (x, y)
        # a leg is done once the robot's projection passed its end, or the next leg is
        # nearer (round a turn sharper than 90 deg the next leg projects before the end)
        while self.index < len(self.waypoints) - 1:
            end, after = self.waypoints[self.index], self.waypoints[self.index + 1]
            if _along(self._leg_from, end, x, y) < 1.0 and _off(self._leg_from, end, x, y) < _off(
                end, after, x, y
            ):
                break
            self._leg_from = (end[0], end[1])
            self.index += 1
        start, end = self._leg_from, self.waypoints[self.index]
        t = min(max(_along(start, end, x, y), 0.0), 1.0)
        px, py = start[0] + t * (end[0] - start[0]), start[1] + t * (end[1] - start[1])
        left, k = self.p.lookahead, self.index
        while True:
            wx, wy, _ = self.waypoints[k]
            step = math.hypot(wx - px, wy - py)
            if step >= left or k == len(self.waypoints) - 1:
                f = min(left / step, 1.0) if step > 0 else 1.0
                return px + f * (wx - px), py + f * (wy - py)
            left -= step
            px, py, k = wx, wy, k + 1

    def command(
        self, x: float, y: float, yaw: float, obstacles: list[tuple[float, float]] = ()
    ) -> tuple[float, float, float]:
        """(vx, vy, wz) in the body frame. `obstacles` are (distance, bearing) in the body frame."""
        if self.done:
            return 0.0, 0.0, 0.0
        gx, gy, gyaw = self.waypoints[-1]
        if (
            math.hypot(gx - x, gy - y) < self.p.goal_tolerance
            and self.index >= len(self.waypoints) - 1
        ):
            self.done = True
            return 0.0, 0.0, 0.0
        tx, ty = self._target(x, y)
        dx, dy = tx - x, ty - y
        dist = math.hypot(dx, dy)
        speed = (
            min(self.p.max_speed, max(MIN_APPROACH_SPEED_M_S, APPROACH_GAIN * dist))
            if self.index == len(self.waypoints) - 1
            else self.p.max_speed
        )
        c, s = math.cos(yaw), math.sin(yaw)
        bx, by = c * dx + s * dy, -s * dx + c * dy  # world -> body
        norm = math.hypot(bx, by) or 1.0
        vx, vy = speed * bx / norm, speed * by / norm
        scale = 1.0
        for d, bearing in obstacles:
            if abs(bearing) < AHEAD_RAD:
                if d < self.p.stop_distance:
                    scale = 0.0
                elif d < self.p.slow_distance:
                    scale = min(
                        scale,
                        (d - self.p.stop_distance) / (self.p.slow_distance - self.p.stop_distance),
                    )
        if scale < 1.0:
            # Keep the sideways part so the robot can step around what blocks it.
            vx *= scale
        heading = math.atan2(dy, dx) if self.p.face_path and dist > self.p.goal_tolerance else gyaw
        wz = max(
            -self.p.max_yaw_rate, min(self.p.max_yaw_rate, self.p.yaw_gain * _wrap(heading - yaw))
        )
        return vx, vy, wz
