"""The planner's work between its keys: paths, poses and frames in, a command a tick out.

`Pilot` holds the navigator (`navigate.py`), the recent poses and the frames of vision
not yet put on the map; the Zenoh callbacks and the service's loop share it under one
lock. Frames are put on the map at the tick, in stamp order, up to a cutoff time (in
lockstep a fixed lag behind the tick, so what a tick sees does not depend on when a
message happened to arrive).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import TYPE_CHECKING

from ragno.services.planner.follow import CommandHold, FollowParams
from ragno.services.planner.fused import FusedPose
from ragno.services.planner.navigate import Navigator, NavParams, PoseHistory

from ragno.msgs import OccupancyGrid, Path, VelocityCommand, Waypoint
from ragno.msgs.stamps import stamp_s
from ragno.nav.route import length
from ragno.robot.geometry import ROBOT
from ragno.robot.plane import robot_half_width, robot_reach_radius

if TYPE_CHECKING:
    import logging

    from ragno.services.planner.settings import PlannerSettings

SEEN_KEPT = 64  # frame stamps remembered to drop a frame sent twice (a lockstep resend)
EPS = 1e-6


def follow_params(cfg: PlannerSettings) -> FollowParams:
    return FollowParams(
        cfg.max_speed,
        cfg.max_yaw_rate,
        cfg.lookahead,
        cfg.goal_tolerance,
        face_path=cfg.face_path,
        stop_distance=cfg.obstacle_stop_m,
        slow_distance=cfg.obstacle_slow_m,
    )


def nav_params(cfg: PlannerSettings) -> NavParams:
    return NavParams(
        half_width=robot_half_width(),
        clearance=cfg.clearance_m,
        reach=robot_reach_radius(),
        corner_clearance=cfg.corner_clearance_m,
        climb_max=cfg.climb_max_m,
        replan_s=cfg.replan_s,
        camera_x=ROBOT.camera.position[0],
    )


class Pilot:
    """The navigator between the callbacks (path, pose, frames) and the loop (`tick`, then
    `report`)."""

    def __init__(self, cfg: PlannerSettings, log: logging.Logger):
        self.nav = Navigator(follow_params(cfg), nav_params(cfg))
        self.hold = CommandHold((cfg.hold_speed, cfg.hold_speed, cfg.hold_yaw_rate))
        self.lock = threading.Lock()
        self.history = PoseHistory()
        self.log = log
        self.active = False  # following a path
        self.blocked = False
        self.late_frames = 0  # frames that arrived after their time was planned
        self.frames_used = 0
        self._frames: list = []  # vision/obstacles not on the map yet
        self._seen: deque[float] = deque(maxlen=SEEN_KEPT)  # frame stamps, arrival order
        self._cutoff = -math.inf
        self._changed, self._done = False, False  # of the last tick
        # pose_source fused: the odometry corrected by vision's state/pose (fused.py)
        self.fused = FusedPose() if cfg.pose_source == "fused" else None
        self.pose = (0.0, 0.0, 0.0)  # the pose of the last tick, as navigated
        self.fused_timeouts = 0  # lockstep ticks that went on without a frame's fused pose
        # A robot that walks the moment it comes up turns its first corners on a gyro bias
        # the gait has not learnt yet (it learns it walking, over ~10 s: 1-1.5 deg of
        # heading by then, ~0.1 m at the goal of a 4 m walk); standing, it learns it from
        # the gyro's mean. Put down, the body still settles by ~1 mrad of turn over its
        # first ~1.5 s, which the feet do not see and the mean takes for bias (divided by
        # the time stood: 1 s left the heading drifting ~1 mrad/s, 3 s a third of that). So
        # a path waits until start_still_s after the first pose.
        self.start_still_s = cfg.start_still_s
        self._first_pose_t: float | None = None
        self._still_logged = False

    # -- inputs (Zenoh threads) -------------------------------------------------------
    def on_path(self, msg: Path) -> None:
        wps = [(w.x, w.y, w.yaw) for w in msg.waypoints]
        with self.lock:
            self.nav.set_path(wps)
            self.hold.sent = None
            self.active = bool(wps)
        self.log.info("new path: %d waypoints, goal %s", len(wps), wps[-1] if wps else "-")

    def on_pose(self, msg) -> None:
        t = stamp_s(msg)
        with self.lock:
            if self._first_pose_t is None:
                self._first_pose_t = t
            if self.fused is not None:
                self.fused.on_odometry(t, msg.x, msg.y, msg.yaw)
            self.history.add(t, *self._corrected(msg))

    def on_fused(self, msg) -> None:
        with self.lock:
            self.fused.on_fused(stamp_s(msg), msg.x, msg.y, msg.yaw)

    def fused_ready(self, cutoff: float) -> bool:
        """Lockstep: whether vision's pose of the last frame stamped up to `cutoff` has come
        (vision publishes it after the frame's obstacles, when its visual odometry is done;
        the sim waits for the obstacles only). True before vision's first pose."""
        with self.lock:
            if self.fused is None or self.fused.latest == -math.inf:
                return True
            due = [s for s in self._seen if s <= cutoff]
            return not due or self.fused.latest >= max(due) - EPS

    def _corrected(self, msg) -> tuple[float, float, float]:
        if self.fused is None:
            return msg.x, msg.y, msg.yaw
        return self.fused.apply(msg.x, msg.y, msg.yaw)

    def on_obstacles(self, msg) -> None:
        t = stamp_s(msg)
        with self.lock:
            if any(abs(t - s) < EPS for s in self._seen):
                return
            self._seen.append(t)
            if t <= self._cutoff:
                self.late_frames += 1
            self._frames.append((t, msg))

    # -- the loop ---------------------------------------------------------------------
    def tick(self, pose, cutoff: float, avoid: bool) -> VelocityCommand:
        """The command for `pose`, after putting the frames stamped up to `cutoff` on the
        map. Not avoiding, the map stays empty and vision's obstacles ahead only slow the
        robot."""
        t = stamp_s(pose)
        with self.lock:
            if self.fused is not None:
                self.fused.update(cutoff)
            self.pose = x, y, yaw = self._corrected(pose)
            near = self._integrate(cutoff, avoid)
            if self._still_to_stand(t):
                return VelocityCommand()
            vx, vy, wz = self.hold(self.nav.command(x, y, yaw, t, near))
            self._changed, self.nav.plan_changed = self.nav.plan_changed, False
            self._done = not self.nav.active
        return VelocityCommand(vx=vx, vy=vy, wz=wz)

    def _still_to_stand(self, t: float) -> bool:
        """Whether the robot still stands for its gyro's bias (see __init__)."""
        first = t if self._first_pose_t is None else self._first_pose_t
        wait = first + self.start_still_s - t
        if wait > EPS and not self._still_logged:
            self._still_logged = True
            self.log.info("standing %.1f s for the gyro's bias before following the path", wait)
        return wait > EPS

    def _integrate(self, cutoff: float, avoid: bool) -> list[tuple[float, float]]:
        due = sorted((f for f in self._frames if f[0] <= cutoff), key=lambda f: f[0])
        self._frames = [f for f in self._frames if f[0] > cutoff]
        self._cutoff = max(self._cutoff, cutoff)
        near = []
        for t, msg in due:
            self.frames_used += 1
            if not avoid:
                near = [(o.distance, o.bearing) for o in msg.obstacles]
                continue
            at = self.history.at(t)
            if at is not None:
                edges = (msg.edge_x, msg.edge_y, msg.edge_hit, msg.edge_height)
                self.nav.observe(at, edges, msg.near_range)
        return near

    def report(self) -> Path | None:
        """After `tick`: the route for planner/path if it changed; logs what happened."""
        route = self.nav.route
        x, y, yaw = self.pose
        path = self._route_msg(route, (x, y)) if self._changed else None
        self._report_blocked(route)
        if self._done and self.active:
            self.active = False
            self.log.info("goal reached at x=%.3f y=%.3f yaw=%.1f deg", x, y, math.degrees(yaw))
        return path

    def map_msg(self) -> OccupancyGrid | None:
        """The map as planner/map (None before the first path)."""
        with self.lock:
            grid = self.nav.map
            if grid is None:
                return None
            return OccupancyGrid(
                frame_id="world",
                resolution=grid.p.resolution,
                width=grid.width,
                height=grid.height,
                origin_x=grid.origin[0],
                origin_y=grid.origin[1],
                occupancy=grid.occupancy_bytes(),
                climbable=grid.climbable_bytes(self.nav.p.climb_max),
            )

    def _report_blocked(self, route) -> None:
        if route.blocked == self.blocked:
            return
        self.blocked = route.blocked
        if route.blocked:
            self.log.warning("blocked: %s; stopped", route.reason)
        else:
            self.log.info("the way is free again")

    def _route_msg(self, route, here: tuple[float, float]) -> Path:
        """The planned route from where the robot is (for planner/path), logged."""
        wps = [Waypoint(x=here[0], y=here[1])] + [
            Waypoint(x=x, y=y, yaw=yaw) for x, y, yaw in route.waypoints
        ]
        self.log.info(
            "route: %d waypoints, %.2f m%s (search %d)",
            len(route.waypoints),
            length(here, route),
            f" (blocked: {route.reason})" if route.blocked else "",
            self.nav.searches,
        )
        return Path(waypoints=wps, frame_id="world")
