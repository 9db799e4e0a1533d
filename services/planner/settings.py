"""The planner's settings: following, the route around obstacles, the pose, the time mode."""

from __future__ import annotations

from dataclasses import dataclass

from ragno.config import Settings, param


@dataclass
class PlannerSettings(Settings):
    rate_hz: float = param(10.0, min=1, max=100, help="velocity command rate while following")
    pose_source: str = param(
        "fused",
        choices=("odometry", "fused", "truth"),
        help="pose the planner follows with: the gait's odometry corrected by vision's "
        "state/pose (fused; the odometry alone while vision publishes none), the gait's "
        "odometry alone, or the sim's truth (evaluation only)",
    )
    max_speed: float = param(0.12, min=0.0, max=0.5, help="m/s")
    max_yaw_rate: float = param(0.6, min=0.0, max=3.0, help="rad/s")
    hold_speed: float = param(
        0.01,
        min=0.0,
        max=0.2,
        help="m/s: a new command is sent when vx or vy moved this much from the last one "
        "sent (else that one again: the gait's stride limiter answers a repeat from its cache)",
    )
    hold_yaw_rate: float = param(
        0.05, min=0.0, max=1.0, help="rad/s: the same for wz (0 and 0: every tick's command)"
    )
    lookahead: float = param(0.15, min=0.02, max=2.0, help="pure-pursuit lookahead, m")
    goal_tolerance: float = param(0.03, min=0.005, max=0.5, help="m")
    face_path: bool = param(True, help="turn to face the direction of travel")
    obstacle_stop_m: float = param(0.12, min=0.0, max=2.0, help="--no-avoid: stop closer")
    obstacle_slow_m: float = param(0.40, min=0.0, max=5.0, help="--no-avoid: slow closer")
    avoid: bool = param(True, help="map vision's obstacles and plan the route around them")
    clearance_m: float = param(
        0.08, min=0.0, max=1.0, help="kept between the robot's footprint and an obstacle"
    )
    corner_clearance_m: float = param(
        0.03,
        min=0.0,
        max=1.0,
        help="kept by the footprint's corners, the robot turned any way (turning round a box)",
    )
    climb_max_m: float = param(
        0.03,
        min=0.0,
        max=0.2,
        help="obstacles seen no taller than this are walked over (conservative: the gait "
        "climbs more)",
    )
    start_still_s: float = param(
        3.0,
        min=0.0,
        max=30.0,
        help="robot s the robot stands when it comes up before it follows a path: the gait "
        "learns the gyro's bias standing (0: walk at once)",
    )
    replan_s: float = param(
        2.0, min=0.1, max=60.0, help="robot s between searches for a shorter route"
    )
    lockstep: bool = param(
        False, help="tick on the poses' sim time and acknowledge on sim/ack (lockstep sim)"
    )
