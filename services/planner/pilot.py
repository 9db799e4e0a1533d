"""The planner's work between its keys: paths, poses and sightings in, a command a tick out.

`Pilot` holds the navigator (`avoid.py`), the recent poses and whether a path is being
followed; the Zenoh callbacks and the service's loop share it under one lock.
"""

from __future__ import annotations

import math
import threading
from typing import TYPE_CHECKING

from ragno.services.planner.avoid import AvoidParams, Navigator, PoseHistory
from ragno.services.planner.follow import FollowParams

from ragno.msgs import Path, VelocityCommand, Waypoint
from ragno.msgs.stamps import stamp_s
from ragno.robot.plane import robot_half_width

if TYPE_CHECKING:
    import logging

    from ragno.services.planner.main import PlannerSettings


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


def avoid_params(cfg: PlannerSettings) -> AvoidParams:
    return AvoidParams(
        half_width=robot_half_width(),
        margin=cfg.clearance_m,
        assumed_depth=cfg.obstacle_depth_m,
        min_hits=cfg.min_sightings,
        max_offset=cfg.max_detour_m,
    )


class Pilot:
    """The navigator between the callbacks (path, pose, sightings) and the loop (`command`,
    then `report`)."""

    def __init__(self, cfg: PlannerSettings, log: logging.Logger):
        self.nav = Navigator(follow_params(cfg), avoid_params(cfg))
        self.lock = threading.Lock()
        self.history = PoseHistory()
        self.log = log
        self.active = False  # following a path
        self.blocked = False
        self._route, self._changed, self._done = None, False, False  # of the last command

    # -- inputs (Zenoh threads) -------------------------------------------------------
    def on_path(self, msg: Path) -> None:
        wps = [(w.x, w.y, w.yaw) for w in msg.waypoints]
        with self.lock:
            self.nav.set_path(wps)
            self.active = bool(wps)
        self.log.info("new path: %d waypoints, goal %s", len(wps), wps[-1] if wps else "-")

    def on_pose(self, msg) -> None:
        with self.lock:
            self.history.add(stamp_s(msg), msg.x, msg.y, msg.yaw)

    def on_obstacles(self, msg, avoid: bool) -> None:
        """Vision's sightings, placed with the pose of the frame's time."""
        with self.lock:
            at = self.history.at(stamp_s(msg))
            if at is not None and avoid:
                self.nav.observe(at, [(o.x, o.y, o.width) for o in msg.obstacles])

    def on_params(self, new: PlannerSettings) -> None:
        self.nav.follower.p = follow_params(new)

    # -- the loop ---------------------------------------------------------------------
    def command(self, pose, obstacles, avoid: bool) -> VelocityCommand:
        """The command for `pose`; `obstacles` (vision's latest, or None) only slow the
        robot when it does not avoid: avoiding, the map's detours keep the clearance."""
        near = (
            [(o.distance, o.bearing) for o in obstacles.obstacles]
            if obstacles and not avoid
            else []
        )
        with self.lock:
            vx, vy, wz = self.nav.command(pose.x, pose.y, pose.yaw, near)
            self._route, changed, self.nav.plan_changed = (
                self.nav.plan,
                self.nav.plan_changed,
                False,
            )
            self._changed, self._done = changed, not self.nav.active
        return VelocityCommand(vx=vx, vy=vy, wz=wz)

    def report(self, pose) -> Path | None:
        """After `command`: the route for planner/path if it changed; logs what happened."""
        route = self._route
        path = self._route_msg(route, (pose.x, pose.y)) if self._changed else None
        self._report_blocked(route)
        if self._done:
            self.active = False
            self.log.info(
                "goal reached at x=%.3f y=%.3f yaw=%.1f deg",
                pose.x,
                pose.y,
                math.degrees(pose.yaw),
            )
        return path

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
            "route: %d waypoints, detours %s%s; obstacles %s",
            len(route.waypoints),
            ", ".join(f"{o:+.2f} m" for o in route.detours) or "none",
            f" (blocked: {route.reason})" if route.blocked else "",
            "; ".join(_extent(h) for h in self.nav.map.confirmed()) or "none",
        )
        return Path(waypoints=wps, frame_id="world")


def _extent(hull) -> str:
    xs, ys = [v[0] for v in hull], [v[1] for v in hull]
    return f"x {min(xs):.2f}..{max(xs):.2f} y {min(ys):.2f}..{max(ys):.2f}"
