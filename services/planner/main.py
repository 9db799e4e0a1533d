"""The trajectory planner (layer 1): follows cmd/path through a map of what vision sees.

Idle until a path arrives: it then publishes cmd/velocity at its rate until the goal is
reached (one zero command), so teleop or `ragno run` timelines can drive the gait
directly when no path is active. It keeps the map (planner/map) and the route
(planner/path). In real time it ticks on the wall clock; with `--lockstep` it ticks on
the poses' sim time and acknowledges each tick on sim/ack, so the lockstep sim waits for
it (services/planner/README.md). The logic is `pilot.py` (callbacks and tick),
`navigate.py` (map, route, replanning) and `follow.py` (pure pursuit).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from ragno.services.planner.pilot import Pilot, follow_params

from ragno.config import Settings, param
from ragno.msgs import LockstepAck, keys
from ragno.msgs.stamps import stamp_s
from ragno.runtime.node import Node, NodeOptions
from ragno.runtime.service import entry

MAX_AGE_S = 1.0  # real time: an older pose is unused (then nothing is sent: the gait holds)
MAP_EVERY_S = 0.5  # planner/map this often (robot time in lockstep, wall in real time)
# Lockstep: a tick at sim time t puts on the map the frames stamped up to t - LAG_S and
# stamps its command t + LAG_S. Two control ticks: by then the frame's obstacles, and the
# command, have had a full sim-gait round trip to arrive, whatever the machine's load.
LAG_S = 0.04
EPS = 1e-6
POSE_WAIT_S = 0.2
FUSED_WAIT_S = 5.0  # lockstep: the longest wait for vision's pose of a frame
FUSED_POLL_S = 0.002


@dataclass
class PlannerSettings(Settings):
    rate_hz: float = param(10.0, min=1, max=100, help="velocity command rate while following")
    pose_source: str = param(
        "odometry",
        choices=("odometry", "fused", "truth"),
        help="pose the planner follows with: the gait's odometry, the odometry corrected by "
        "vision's state/pose (fused; lockstep runs with it do not repeat yet), or the sim's "
        "truth (evaluation only)",
    )
    max_speed: float = param(0.12, min=0.0, max=0.5, help="m/s")
    max_yaw_rate: float = param(0.6, min=0.0, max=3.0, help="rad/s")
    lookahead: float = param(0.15, min=0.02, max=2.0, help="pure-pursuit lookahead, m")
    goal_tolerance: float = param(0.03, min=0.005, max=0.5, help="m")
    face_path: bool = param(True, help="turn to face the direction of travel")
    obstacle_stop_m: float = param(0.12, min=0.0, max=2.0, help="--no-avoid: stop closer")
    obstacle_slow_m: float = param(0.40, min=0.0, max=5.0, help="--no-avoid: slow closer")
    avoid: bool = param(True, help="map vision's obstacles and plan the route around them")
    clearance_m: float = param(
        0.08, min=0.0, max=1.0, help="kept between the robot's footprint and an obstacle"
    )
    climb_max_m: float = param(
        0.03,
        min=0.0,
        max=0.2,
        help="obstacles seen no taller than this are walked over (conservative: the gait "
        "climbs more)",
    )
    replan_s: float = param(
        2.0, min=0.1, max=60.0, help="robot s between searches for a shorter route"
    )
    lockstep: bool = param(
        False, help="tick on the poses' sim time and acknowledge on sim/ack (lockstep sim)"
    )


def main(cfg: PlannerSettings, opts: NodeOptions) -> int:
    with Node("planner", opts, params=cfg) as node:
        pilot = Pilot(cfg, node.log)
        pubs = (node.publisher(keys.CMD_VELOCITY), node.publisher(keys.PATH))
        map_pub = node.publisher(keys.MAP)
        pose_key = keys.TRUTH_POSE if cfg.pose_source == "truth" else keys.STATE_ODOM
        if cfg.pose_source == "fused":
            node.subscribe(keys.STATE_POSE, pilot.on_fused)
            node.add_stat("fused_poses", lambda: float(pilot.fused.used))
            node.add_stat("fused_timeouts", lambda: float(pilot.fused_timeouts))
        node.subscribe(keys.CMD_PATH, pilot.on_path)
        node.subscribe(keys.OBSTACLES, pilot.on_obstacles)
        node.add_stat("following", lambda: float(pilot.active))
        node.add_stat("blocked", lambda: float(pilot.blocked))
        node.add_stat("searches", lambda: float(pilot.nav.searches))
        node.add_stat("late_frames", lambda: float(pilot.late_frames))
        node.on_params(lambda new: setattr(pilot.nav.follower, "p", follow_params(new)))
        if cfg.lockstep:
            _lockstep(node, cfg, pilot, pubs, map_pub, node.inbox(pose_key))
        else:
            _realtime(node, cfg, pilot, pubs, map_pub, pose_key)
    return 0


def _step(node, pilot, pubs, pose, cutoff: float, stamp: float) -> None:
    """One tick: the command (and the route when it changed) while following a path."""
    if not pilot.active:
        return
    cmd = pilot.tick(pose, cutoff, node.params.avoid)
    pubs[0].put(cmd, stamp=stamp)
    route = pilot.report()
    if route is not None:
        pubs[1].put(route)


def _realtime(node, cfg, pilot, pubs, map_pub, pose_key) -> None:
    """Ticks on the wall clock with the latest pose; frames go on the map as they come.
    Velocity commands carry the pose's stamp (sim time in the sim), so a lockstep gait
    applies them at once."""
    pose = node.latest(pose_key)
    node.subscribe(pose_key, pilot.on_pose)
    next_map = 0.0
    for _ in node.ticks(cfg.rate_hz):
        p = pose.get(max_age=MAX_AGE_S)
        if p is None:
            continue
        _step(node, pilot, pubs, p, math.inf, stamp_s(p))
        if time.monotonic() >= next_map:
            next_map = time.monotonic() + MAP_EVERY_S
            _put_map(pilot, map_pub, stamp_s(p))


def _lockstep(node, cfg, pilot, pubs, map_pub, poses) -> None:
    """Ticks on the poses' sim time (every 1/rate_hz), each acknowledged on sim/ack with
    the next tick's time: the sim does not pass that time before the next acknowledgement."""
    ack_pub = node.publisher(keys.LOCKSTEP_ACK)
    period = 1.0 / cfg.rate_hz
    next_t, next_map = None, 0.0
    while not node.stopping:
        p = poses.get(POSE_WAIT_S)
        if p is None:
            continue
        pilot.on_pose(p)
        t = stamp_s(p)
        if next_t is not None and next_t - 2 * period < t < next_t - EPS:
            continue  # between ticks (a time far back: the sim restarted, tick now)
        _wait_fused(node, pilot, t - LAG_S)
        _step(node, pilot, pubs, p, t - LAG_S, t + LAG_S)
        if t >= next_map - EPS or t < next_map - 2 * MAP_EVERY_S:
            next_map = t + MAP_EVERY_S
            _put_map(pilot, map_pub, t)
        next_t = (math.floor(t / period + EPS) + 1) * period
        ack = LockstepAck(party="planner", until=next_t)
        ack.header.stamp.CopyFrom(p.header.stamp)
        ack_pub.put(ack)


def _wait_fused(node, pilot, cutoff: float) -> None:
    """Lockstep, fused pose: until vision's pose of the last frame up to the cutoff is in
    (it may come after the frame's acknowledgement), at most FUSED_WAIT_S (then counted)."""
    deadline = time.monotonic() + FUSED_WAIT_S
    while not pilot.fused_ready(cutoff) and not node.stopping:
        if time.monotonic() >= deadline:
            pilot.fused_timeouts += 1
            return
        time.sleep(FUSED_POLL_S)


def _put_map(pilot, map_pub, t: float) -> None:
    msg = pilot.map_msg()
    if msg is not None:
        map_pub.put(msg, stamp=t)


register, run = entry("planner", PlannerSettings, main)
