"""The trajectory planner (layer 1): follows cmd/path through a map of what vision sees.

Idle until a path arrives: it then publishes cmd/velocity at its rate until the goal is
reached (one zero command), so teleop or `ragno run` timelines can drive the gait
directly when no path is active. It keeps the map (planner/map) and the route
(planner/path). In real time it ticks on the wall clock; with `--lockstep` it ticks on
the poses' sim time and acknowledges each tick on sim/ack, so the lockstep sim waits for
it (services/planner/README.md). The logic is `pilot.py` (callbacks and tick),
`navigate.py` (map, route, replanning), `follow.py` (pure pursuit) and `loops.py` (the
time modes); `settings.py` its settings.
"""

from __future__ import annotations

from ragno.services.planner.loops import lockstep, realtime
from ragno.services.planner.pilot import Pilot, follow_params
from ragno.services.planner.settings import PlannerSettings

from ragno.msgs import keys
from ragno.runtime.node import Node
from ragno.runtime.options import NodeOptions
from ragno.runtime.service import entry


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
        node.add_stat("held_commands", lambda: float(pilot.hold.held))
        node.on_params(lambda new: setattr(pilot.nav.follower, "p", follow_params(new)))
        if cfg.lockstep:
            lockstep(node, cfg, pilot, pubs, map_pub, node.inbox(pose_key))
        else:
            realtime(node, cfg, pilot, pubs, map_pub, pose_key)
    return 0


register, run = entry("planner", PlannerSettings, main)
