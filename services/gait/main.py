"""The gait service: velocity and gait commands in; joint commands, leg phases and odometry out.

The callbacks only keep the latest state (state.py); commands wait in Zenoh's rings and a
queue (commands.py); the engine (`ragno.gait.GaitEngine`) runs on the loop thread alone
(service.py), ticking as clock.py decides (once per robot state in real time, once per
sim/clock tick in lockstep), and outputs.py sends what each tick computed. See README.md.
"""

from __future__ import annotations

import logging

from ragno.services.gait.service import GaitService

from ragno.gait import GaitEngine, GaitSettings
from ragno.runtime.node import Node
from ragno.runtime.options import NodeOptions
from ragno.runtime.priority import CONTROL
from ragno.runtime.service import entry

log = logging.getLogger("ragno.gait")


def main(cfg: GaitSettings, opts: NodeOptions) -> int:
    with Node("gait", opts, params=cfg) as node:
        svc = GaitService(node, cfg)
        how = (
            "lockstep"
            if cfg.lockstep
            else f"real time {cfg.rate_hz:g} Hz (lockstep when the sim's clock says so)"
        )
        log.info("gait: %s, %s", cfg.gait, how)
        svc.run()
        log.info(
            "gait: stopped after %d ticks (%d gait switches, %d robot ticks skipped)",
            svc.ticks,
            svc.engine.switches,
            svc.clock.robot_ticks_skipped,
        )
    return 0


register, run = entry("gait", GaitSettings, main, check=GaitEngine, priority=CONTROL)
