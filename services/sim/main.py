"""The simulator service: Ragno in MuJoCo on a scenario's terrain, the robot's keys, two time modes.

The node: settings (settings.py), the Node, the service side (service.py), which runs the
tick loop (loop.py) in the physics process (worker.py, over channel.py) or here.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen camera; must precede `import mujoco`

import logging  # noqa: E402
import sys  # noqa: E402

from ragno.services.sim.service import SimService  # noqa: E402
from ragno.services.sim.settings import SimSettings  # noqa: E402

from ragno.runtime.node import Node  # noqa: E402
from ragno.runtime.options import NodeOptions  # noqa: E402
from ragno.runtime.priority import ROBOT  # noqa: E402
from ragno.runtime.service import entry  # noqa: E402
from ragno.scenario import ScenarioError  # noqa: E402
from ragno.twin.settings import scenario_of  # noqa: E402

log = logging.getLogger("ragno.sim")
logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's start-up chatter


def main(cfg: SimSettings, opts: NodeOptions) -> int:
    from ragno.twin.model import log_warnings

    log_warnings(log)
    try:
        scenario = scenario_of(cfg)
    except ScenarioError as exc:
        print(f"ragno sim: bad scenario: {exc}", file=sys.stderr)
        return 2
    with Node("sim", opts, params=cfg) as node:
        svc = SimService(node, cfg, scenario)
        log.info(
            "sim: scenario %r (%s terrain), %s, control %.0f Hz, physics %.1f ms%s",
            scenario.name,
            scenario.terrain.kind,
            cfg.time_mode(),
            cfg.control_rate,
            cfg.timestep * 1000,
            " in its own process" if SimService.own_process(cfg) else "",
        )
        try:
            return svc.run()
        finally:
            f = svc.figures
            log.info(
                "sim: stopped at t=%.3f s (tick %d); %d commands applied, %d rejected, "
                "%d stale, %d lockstep timeouts",
                f.get("sim_time", 0.0),
                f.get("tick", 0),
                f.get("commands_applied", 0),
                svc.rejected(),
                f.get("commands_stale", 0),
                f.get("lockstep_timeouts", 0),
            )


register, run = entry("sim", SimSettings, main, priority=ROBOT)
