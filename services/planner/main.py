"""The trajectory planner (layer 1): follows a path from cmd/path, slowing for vision's obstacles.

Idle until a path arrives: it then publishes cmd/velocity at its rate until the goal is
reached (one zero command), so teleop or `ragno run` timelines can drive the gait
directly when no path is active.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from ragno.config import Config, add_config_args, config_from_args, param
from ragno.msgs import Path, VelocityCommand, keys
from ragno.node import Node, NodeOptions, add_node_args, node_options_from_args, run_main
from services.planner.follow import FollowParams, PathFollower


@dataclass
class PlannerConfig(Config):
    rate_hz: float = param(10.0, min=1, max=100, help="velocity command rate while following")
    pose_source: str = param("odometry", choices=("odometry", "truth"),
                             help="pose the planner follows with (truth: sim evaluation only)")
    max_speed: float = param(0.12, min=0.0, max=0.5, help="m/s")
    max_yaw_rate: float = param(0.6, min=0.0, max=3.0, help="rad/s")
    lookahead: float = param(0.15, min=0.02, max=2.0, help="pure-pursuit lookahead, m")
    goal_tolerance: float = param(0.03, min=0.005, max=0.5, help="m")
    face_path: bool = param(True, help="turn to face the direction of travel")
    obstacle_stop_m: float = param(0.12, min=0.0, max=2.0, help="stop forward motion closer")
    obstacle_slow_m: float = param(0.40, min=0.0, max=5.0, help="slow down closer than this")


def _follow_params(cfg: PlannerConfig) -> FollowParams:
    return FollowParams(cfg.max_speed, cfg.max_yaw_rate, cfg.lookahead, cfg.goal_tolerance,
                        face_path=cfg.face_path, stop_distance=cfg.obstacle_stop_m,
                        slow_distance=cfg.obstacle_slow_m)


def main(cfg: PlannerConfig, opts: NodeOptions) -> int:
    with Node("planner", opts, params=cfg) as node:
        follower = PathFollower(_follow_params(cfg))
        vel_pub = node.publisher(keys.CMD_VELOCITY)
        path_pub = node.publisher(keys.PATH)
        pose = node.latest(keys.STATE_ODOM if cfg.pose_source == "odometry" else keys.TRUTH_POSE)
        obstacles = node.latest(keys.OBSTACLES)
        state = {"active": False}

        def on_path(msg: Path) -> None:
            wps = [(w.x, w.y, w.yaw) for w in msg.waypoints]
            follower.set_path(wps)
            state["active"] = bool(wps)
            node.log.info("new path: %d waypoints, goal %s", len(wps), wps[-1] if wps else "-")
            path_pub.put(Path(waypoints=msg.waypoints, frame_id="world"))

        node.subscribe(keys.CMD_PATH, on_path)
        node.on_params(lambda new: setattr(follower, "p", _follow_params(new)))
        node.add_stat("following", lambda: float(state["active"]))
        for _ in node.ticks(cfg.rate_hz):
            if not state["active"]:
                continue
            p = pose.get(max_age=1.0)
            if p is None:
                continue                 # no pose: send nothing, the gait holds its stance
            obs = obstacles.get(max_age=1.0)
            near = [(o.distance, o.bearing) for o in obs.obstacles] if obs else []
            vx, vy, wz = follower.command(p.x, p.y, p.yaw, near)
            vel_pub.put(VelocityCommand(vx=vx, vy=vy, wz=wz))
            if follower.done:
                state["active"] = False
                node.log.info("goal reached at x=%.3f y=%.3f yaw=%.1f deg", p.x, p.y,
                              math.degrees(p.yaw))
    return 0


def register(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser, PlannerConfig)
    add_node_args(parser)


def run(args: argparse.Namespace) -> int:
    return run_main(lambda: main(config_from_args(PlannerConfig, "planner", args),
                                 node_options_from_args(args)))
