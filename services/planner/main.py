"""The trajectory planner (layer 1): follows cmd/path, detouring around vision's obstacles.

Idle until a path arrives: it then publishes cmd/velocity at its rate until the goal is
reached (one zero command), so teleop or `ragno run` timelines can drive the gait
directly when no path is active. The logic is `pilot.py` (callbacks and tick),
`avoid.py` (obstacle map, detours) and `follow.py` (pure pursuit).
"""

from __future__ import annotations

from dataclasses import dataclass

from ragno.services.planner.pilot import Pilot

from ragno.config import Settings, param
from ragno.msgs import keys
from ragno.msgs.stamps import stamp_s
from ragno.runtime.node import Node, NodeOptions
from ragno.runtime.service import entry

MAX_AGE_S = 1.0  # an older pose (then nothing is sent: the gait holds) or sighting is unused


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


def main(cfg: PlannerSettings, opts: NodeOptions) -> int:
    with Node("planner", opts, params=cfg) as node:
        pilot = Pilot(cfg, node.log)
        vel_pub = node.publisher(keys.CMD_VELOCITY)
        path_pub = node.publisher(keys.PATH)
        pose_key = keys.STATE_ODOM if cfg.pose_source == "odometry" else keys.TRUTH_POSE
        pose = node.latest(pose_key)
        obstacles = node.latest(keys.OBSTACLES)
        node.subscribe(keys.CMD_PATH, pilot.on_path)
        node.subscribe(pose_key, pilot.on_pose)
        node.subscribe(keys.OBSTACLES, lambda m: pilot.on_obstacles(m, node.params.avoid))
        node.on_params(pilot.on_params)
        node.add_stat("following", lambda: float(pilot.active))
        node.add_stat("blocked", lambda: float(pilot.blocked))
        node.add_stat("detour_m", lambda: pilot.nav.max_offset)
        for _ in node.ticks(cfg.rate_hz):
            p = pose.get(max_age=MAX_AGE_S) if pilot.active else None
            if p is None:
                continue
            cmd = pilot.command(p, obstacles.get(max_age=MAX_AGE_S), node.params.avoid)
            # Stamped with the pose's time (sim time in the sim): a lockstep gait applies it
            # at once instead of holding it for a wall-clock time its sim never reaches.
            vel_pub.put(cmd, stamp=stamp_s(p))
            route = pilot.report(p)
            if route is not None:
                path_pub.put(route)
    return 0


register, run = entry("planner", PlannerSettings, main)
