"""The planner's logic without I/O: the map, the reference waypoints, the route, pure pursuit.

A path (cmd/path) is a list of reference waypoints, followed in order. The map
(ragno/nav/grid.py) covers them and the robot's start; each camera frame is placed in it
with the pose of its time (`PoseHistory`). The route (ragno/nav/route.py: A* on the
inflated map, leg by leg through the waypoints not reached yet) is searched when a path
arrives, when the map changes so that the route is no longer open, when the route is
blocked and the map changes (blocked is reported only while no way exists on the map),
and every `replan_s` of robot time when the map changed meanwhile (a shorter way may have
appeared). Everything is driven by the inputs' stamps, never a wall clock, so a lockstep
run gives the same route every time.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from ragno.services.planner.follow import FollowParams, PathFollower

from ragno.msgs.stamps import TimeBase
from ragno.nav.grid import GridParams, OccupancyGrid
from ragno.nav.route import Inflated, Route, plan_route, route_open
from ragno.nav.search import SearchParams, inflation
from ragno.robot.plane import robot_footprint, transform

Pose2 = tuple[float, float, float]


@dataclass(frozen=True)
class NavParams:
    half_width: float = 0.158  # m, the standing footprint's (ragno.robot.plane)
    clearance: float = 0.08  # m kept beyond it
    reach: float = 0.228  # m, the footprint's corners from the body origin
    corner_clearance: float = 0.03  # m the corners keep, the robot turned any way
    climb_max: float = 0.03  # m: lower obstacles are walked over
    replan_s: float = 2.0  # s of robot time between searches for a better route
    waypoint_tolerance: float = 0.2  # m: an intermediate waypoint this near is reached
    camera_x: float = 0.125  # m, the camera ahead of the body origin
    max_range: float = 1.5  # m, the vision's range
    grid: GridParams = field(default_factory=GridParams)

    def search(self) -> SearchParams:
        grow = inflation(self.half_width, self.clearance, self.reach, self.corner_clearance)
        return SearchParams(inflation=grow, footprint=self.half_width)


class Navigator:
    """Map, route and follower of one robot (module doc)."""

    def __init__(self, follow: FollowParams, p: NavParams):
        self.p = p
        self.follower = PathFollower(follow)
        self.map: OccupancyGrid | None = None
        self.refs: list[Pose2] = []  # reference waypoints not reached yet
        self._pending: list[Pose2] | None = None
        self.route = Route()
        self.plan_changed = False  # a new route to publish (planner/path)
        self.searches = 0
        self._planned = (-1, -math.inf)  # (map version, robot time) of the last search

    @property
    def active(self) -> bool:
        return self._pending is not None or not self.follower.done or self.route.blocked

    @property
    def blocked(self) -> bool:
        return self.route.blocked

    def set_path(self, waypoints: list[Pose2]) -> None:
        """New reference waypoints; followed from the robot's pose at the next command."""
        self._pending = list(waypoints) if waypoints else None
        if not waypoints:
            self.refs, self.route = [], Route()
            self.follower.set_path([])

    def observe(self, pose: Pose2, edges, near_range: float) -> bool:
        """One frame's free-space edges (vision/obstacles) seen from `pose`; True if the
        map's obstacles changed."""
        if self.map is None:
            return False
        return self.map.integrate(
            pose, self.p.camera_x, edges, near_range, max_range=self.p.max_range
        )

    def command(
        self, x: float, y: float, yaw: float, t: float, near: list[tuple[float, float]] = ()
    ) -> tuple[float, float, float]:
        """(vx, vy, wz), body frame, for the pose at robot time t; `near` (vision's
        distance, bearing) only slow the robot (services/planner/follow.py)."""
        if self._pending is not None:
            self._start(x, y)
        if not self.refs:
            return 0.0, 0.0, 0.0
        self.map.clear_footprint(transform(robot_footprint(), x, y, yaw))
        self._advance(x, y)
        if self._needs_search(x, y, t):
            self._search(x, y, t)
        if self.route.blocked:
            return 0.0, 0.0, 0.0
        out = self.follower.command(x, y, yaw, near)
        if self.follower.done:
            self.refs = []
        return out

    # ----------------------------------------------------------------------------
    def _start(self, x: float, y: float) -> None:
        self.refs, self._pending = self._pending, None
        self.map = OccupancyGrid.around([(x, y)] + [(w[0], w[1]) for w in self.refs], self.p.grid)
        self.route = Route()
        self._planned = (-1, -math.inf)

    def _advance(self, x: float, y: float) -> None:
        """Drop the intermediate reference waypoints the robot has reached."""
        while len(self.refs) > 1:
            passed = bool(self.route.marks) and self.follower.index > self.route.marks[0]
            if not passed and math.hypot(self.refs[0][0] - x, self.refs[0][1] - y) > (
                self.p.waypoint_tolerance
            ):
                return
            self.refs.pop(0)
            self.route = Route(self.route.waypoints, self.route.marks[1:])

    def _needs_search(self, x: float, y: float, t: float) -> bool:
        version, at = self._planned
        if version < 0:
            return True
        if self.map.version == version:
            return False
        if self.route.blocked or t - at >= self.p.replan_s:
            return True
        inf = Inflated.of(self.map, self.p.climb_max, (x, y), self.p.search())
        ahead = Route(self.route.waypoints[self.follower.index :])
        return not route_open(inf, (x, y), ahead)

    def _search(self, x: float, y: float, t: float) -> None:
        route = plan_route(self.map, self.p.climb_max, (x, y), self.refs, self.p.search())
        self.searches += 1
        self._planned = (self.map.version, t)
        if route.waypoints != self.route.waypoints or route.blocked != self.route.blocked:
            self.plan_changed = True
            if not route.blocked:
                self.follower.set_path(route.waypoints)
        self.route = route


class PoseHistory:
    """Recent stamped poses, to place a camera frame's sightings with the pose of its time."""

    def __init__(self, keep_s: float = 3.0):
        self.keep_s = keep_s
        self._poses: deque[tuple[float, float, float, float]] = deque()
        self.timebase = TimeBase()

    def add(self, t: float, x: float, y: float, yaw: float) -> None:
        if self.timebase.restarted(t):
            # the robot's clock restarted: the old poses would never age out (the deque
            # would grow and every lookup slow down) and would answer for the new times
            self._poses.clear()
        self._poses.append((t, x, y, yaw))
        while self._poses and self._poses[0][0] < t - self.keep_s:
            self._poses.popleft()

    def at(self, t: float, tolerance: float = 0.25) -> tuple[float, float, float] | None:
        """The pose nearest in time to t, None if none is within `tolerance` s."""
        if not self._poses:
            return None
        best = min(self._poses, key=lambda q: abs(q[0] - t))
        return best[1:] if abs(best[0] - t) <= tolerance else None
