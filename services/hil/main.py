"""The hil service: the real firmware in simavr drives the MuJoCo robot, the bridge over a pty.

Processes (docs/hil.md):

    gait --cmd/joints--> bridge --pty--> hil-harness (1x ATmega128 + 6x ATmega8, simavr)
                           ^                 |  pulse widths      ^ pots, switches,
                           |                 v                    | accel, gyro (mV)
    gait <--state/*------ bridge           this service: MuJoCo physics (ragno.twin.engine)
                                             --> truth/pose, sim/clock

The harness is a child process on a line protocol (harness.py), stepped with the physics
one sync period at a time (coupling.py). The robot contract's state/* come from the
firmware through the bridge, exactly as on the robot; this service (service.py)
publishes what only a simulator knows: truth/pose and sim/clock (the stack's clock is the
harness's simulated time).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # must precede `import mujoco`

import logging  # noqa: E402
import sys  # noqa: E402

from ragno.services.hil import harness as hh  # noqa: E402
from ragno.services.hil.faults import Faults  # noqa: E402
from ragno.services.hil.service import HilService, start_bridge, stop_bridge  # noqa: E402
from ragno.services.hil.settings import HilSettings  # noqa: E402

from ragno.config import ConfigError  # noqa: E402
from ragno.runtime.node import Node  # noqa: E402
from ragno.runtime.options import NodeOptions  # noqa: E402
from ragno.runtime.priority import NORMAL  # noqa: E402
from ragno.runtime.service import entry  # noqa: E402
from ragno.scenario import ScenarioError  # noqa: E402
from ragno.twin.settings import scenario_of  # noqa: E402

log = logging.getLogger("ragno.hil")


def main(cfg: HilSettings, opts: NodeOptions) -> int:
    try:
        scenario = scenario_of(cfg)
    except ScenarioError as exc:
        print(f"ragno hil: bad scenario: {exc}", file=sys.stderr)
        return 2
    try:
        Faults.from_settings(cfg.horn_offsets_us, cfg.reversed_servos, cfg.swap_cs, cfg.dead_legs)
    except ConfigError as exc:
        print(f"ragno hil: {exc}", file=sys.stderr)
        return 2
    if cfg.build:
        try:
            hh.build(firmware=not (cfg.master_elf and cfg.leg_elf))
        except hh.HarnessError as exc:
            print(f"ragno hil: {exc}", file=sys.stderr)
            return 2
    with Node("hil", opts, params=cfg) as node:
        svc = HilService(node, cfg, scenario)
        bridge = None
        try:
            svc.c.start()
            if cfg.bridge:
                bridge = start_bridge(svc.c.pty, cfg)
            svc.run()
        except hh.HarnessError as exc:
            if node.stopping:
                return 0
            log.error("hil: %s", exc)
            return 1
        finally:
            stop_bridge(bridge, svc.c)
            bye = svc.c.close()
            log.info(
                "hil: stopped at t=%.3f s (%.1f s wall waiting for the gait, %d clocks "
                "resent, %d timeouts); harness %s",
                svc.c.engine.time,
                svc.wait_s,
                svc.resent,
                svc.timeouts,
                " ".join(f"{k}={v}" for k, v in bye.items()),
            )
    return 0


# NORMAL: simavr's seven AVR cores run flat out; in a real-time class they would take the
# host from everything, the gait and the reflex that answer them included
register, run = entry("hil", HilSettings, main, priority=NORMAL)
