"""The trajectory planner (layer 1): follows a path from cmd/path, detouring around vision's obstacles.

Idle until a path arrives: it then publishes cmd/velocity at its rate until the goal is
reached (one zero command), so teleop or `ragno run` timelines can drive the gait
directly when no path is active. The logic is services/planner/avoid.py (`Navigator`);
this file wires it to the keys.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

from ragno.services.planner.avoid import AvoidParams, Navigator, PoseHistory
from ragno.services.planner.follow import FollowParams

from ragno.config import Settings, param
from ragno.msgs import Path, VelocityCommand, Waypoint, keys
from ragno.msgs.stamps import stamp_s
from ragno.robot.plane import robot_half_width
from ragno.runtime.node import Node, NodeOptions
from ragno.runtime.service import entry


@dataclass
class PlannerSettings(Settings):
    rate_hz: float = param(10.0, min=1, max=100, help="velocity command rate while following")
    pose_source: str = param(
        "odometry",
        choices=("odometry", "truth"),
        help="pose the planner follows with (truth: sim evaluation only)",
    )
    max_speed: float = param(0.12, min=0.0, max=0.5, help="m/s")
    max_yaw_rate: float = param(0.6, min=0.0, max=3.0, help="rad/s")
    lookahead: float = param(0.15, min=0.02, max=2.0, help="pure-pursuit lookahead, m")
    goal_tolerance: float = param(0.03, min=0.005, max=0.5, help="m")
    face_path: bool = param(True, help="turn to face the direction of travel")
    obstacle_stop_m: float = param(0.12, min=0.0, max=2.0, help="stop forward motion closer")
    obstacle_slow_m: float = param(0.40, min=0.0, max=5.0, help="slow down closer than this")
    avoid: bool = param(True, help="plan detours around vision's obstacles")
    clearance_m: float = param(
        0.08, min=0.0, max=1.0, help="kept between the robot's footprint and an obstacle"
    )
    obstacle_depth_m: float = param(
        0.15, min=0.0, max=2.0, help="assumed depth of an obstacle behind its seen face"
    )
    max_detour_m: float = param(
        1.0, min=0.0, max=10.0, help="a detour needing a wider offset counts as blocked"
    )
    min_sightings: int = param(3, min=1, max=100, help="sightings before planning around one")


def _follow_params(cfg: PlannerSettings) -> FollowParams:
    return FollowParams(
        cfg.max_speed,
        cfg.max_yaw_rate,
        cfg.lookahead,
        cfg.goal_tolerance,
        face_path=cfg.face_path,
        stop_distance=cfg.obstacle_stop_m,
        slow_distance=cfg.obstacle_slow_m,
    )


def _avoid_params(cfg: PlannerSettings) -> AvoidParams:
    return AvoidParams(
        half_width=robot_half_width(),
        margin=cfg.clearance_m,
        assumed_depth=cfg.obstacle_depth_m,
        min_hits=cfg.min_sightings,
        max_offset=cfg.max_detour_m,
    )


def main(cfg: PlannerSettings, opts: NodeOptions) -> int:
    with Node("planner", opts, params=cfg) as node:
        nav = Navigator(_follow_params(cfg), _avoid_params(cfg))
        lock = threading.Lock()  # callbacks and the loop share the navigator
        vel_pub = node.publisher(keys.CMD_VELOCITY)
        path_pub = node.publisher(keys.PATH)
        pose_key = keys.STATE_ODOM if cfg.pose_source == "odometry" else keys.TRUTH_POSE
        pose = node.latest(pose_key)
        history = PoseHistory()
        obstacles = node.latest(keys.OBSTACLES)
        state = {"active": False, "blocked": False}

        def on_path(msg: Path) -> None:
            wps = [(w.x, w.y, w.yaw) for w in msg.waypoints]
            with lock:
                nav.set_path(wps)
                state["active"] = bool(wps)
            node.log.info("new path: %d waypoints, goal %s", len(wps), wps[-1] if wps else "-")

        def on_pose(msg) -> None:
            with lock:
                history.add(stamp_s(msg), msg.x, msg.y, msg.yaw)

        def on_obstacles(msg) -> None:
            with lock:
                at = history.at(stamp_s(msg))
                if at is not None and node.params.avoid:
                    nav.observe(at, [(o.x, o.y, o.width) for o in msg.obstacles])

        node.subscribe(keys.CMD_PATH, on_path)
        node.subscribe(pose_key, on_pose)
        node.subscribe(keys.OBSTACLES, on_obstacles)
        node.on_params(lambda new: setattr(nav.follower, "p", _follow_params(new)))
        node.add_stat("following", lambda: float(state["active"]))
        node.add_stat("blocked", lambda: float(state["blocked"]))
        node.add_stat("detour_m", lambda: nav.max_offset)
        for _ in node.ticks(cfg.rate_hz):
            if not state["active"]:
                continue
            p = pose.get(max_age=1.0)
            if p is None:
                continue  # no pose: send nothing, the gait holds its stance
            obs = obstacles.get(max_age=1.0)
            # Avoiding, the map's detours keep the clearance; raw slowing is for avoid=false.
            near = (
                [(o.distance, o.bearing) for o in obs.obstacles]
                if obs and not node.params.avoid
                else []
            )
            with lock:
                vx, vy, wz = nav.command(p.x, p.y, p.yaw, near)
                route, changed, nav.plan_changed = nav.plan, nav.plan_changed, False
                done = not nav.active
            # Stamped with the pose's time (sim time in the sim): a lockstep gait applies it
            # at once instead of holding it for a wall-clock time its sim never reaches.
            vel_pub.put(VelocityCommand(vx=vx, vy=vy, wz=wz), stamp=stamp_s(p))
            if changed:
                _report(node, path_pub, route, (p.x, p.y), nav.map.confirmed())
            if route.blocked != state["blocked"]:
                state["blocked"] = route.blocked
                node.log.warning(
                    "blocked: %s; stopped", route.reason
                ) if route.blocked else node.log.info("the way is free again")
            if done:
                state["active"] = False
                node.log.info(
                    "goal reached at x=%.3f y=%.3f yaw=%.1f deg", p.x, p.y, math.degrees(p.yaw)
                )
    return 0


def _report(node: Node, pub, route, here: tuple[float, float], known) -> None:
    """Publish the planned route on planner/path (from where the robot is) and log it."""
    wps = [Waypoint(x=here[0], y=here[1])] + [
        Waypoint(x=x, y=y, yaw=yaw) for x, y, yaw in route.waypoints
    ]
    pub.put(Path(waypoints=wps, frame_id="world"))
    node.log.info(
        "route: %d waypoints, detours %s%s; obstacles %s",
        len(route.waypoints),
        ", ".join(f"{o:+.2f} m" for o in route.detours) or "none",
        f" (blocked: {route.reason})" if route.blocked else "",
        "; ".join(
            f"x {min(v[0] for v in h):.2f}..{max(v[0] for v in h):.2f} y {min(v[1] for v in h):.2f}..{max(v[1] for v in h):.2f}"
            for h in known
        )
        or "none",
    )


register, run = entry("planner", PlannerSettings, main)
