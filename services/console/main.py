"""The operator's web console: the robot live, short steps with a predicted ghost, driving, e-stop.

The node keeps the latest of the robot's keys (live.py), serves the page and its
WebSocket (web.py), checks the page's commands (commands.py) and drives through the
lease holder's commands (operator.py, shortstep.py). See README.md.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # the prediction's robot; must precede mujoco

import logging  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402

from ragno.services.console.commands import Commands  # noqa: E402
from ragno.services.console.live import LiveState  # noqa: E402
from ragno.services.console.operator import Operator, Publishers  # noqa: E402
from ragno.services.console.shortstep import ShortSteps  # noqa: E402
from ragno.services.console.web import WebServer  # noqa: E402

from ragno.config import Settings, param  # noqa: E402
from ragno.msgs import keys  # noqa: E402
from ragno.runtime.node import Node  # noqa: E402
from ragno.runtime.options import NodeOptions  # noqa: E402
from ragno.runtime.service import entry  # noqa: E402

log = logging.getLogger("ragno.console")
LOOP_HZ = 50.0  # the dead-man and drive loop


@dataclass
class ConsoleSettings(Settings):
    host: str = param("127.0.0.1", help="address to serve the page on (0.0.0.0: every interface)")
    port: int = param(8080, min=0, max=65535, help="HTTP port of the page (0: any free port)")
    rate_hz: float = param(10.0, min=1.0, max=50.0, help="state updates to the page per second")
    deadman_s: float = param(
        0.4,
        min=0.1,
        max=2.0,
        help="stop when the page's drive command is not repeated for this long (a lost page; "
        "a released key stops at once)",
    )
    pose_source: str = param(
        "auto",
        choices=("auto", "truth", "odometry"),
        help="pose shown (auto: truth when a sim gives it)",
    )


def main(cfg: ConsoleSettings, opts: NodeOptions) -> int:
    with Node("console", opts, params=cfg) as node:
        live = LiveState(cfg.pose_source)
        pubs = Publishers(
            node.publisher(keys.CMD_VELOCITY),
            node.publisher(keys.CMD_GAIT),
            node.publisher(keys.CMD_PATH),
            live.sim_time,
        )
        web: WebServer | None = None
        publish = lambda m: web.broadcast(m) if web else None  # noqa: E731
        op = Operator(pubs, cfg.deadman_s, notify=lambda text: live.note(text, live.sim_time()))
        steps = ShortSteps(op, live, node.session, node.robot, publish)
        commands = Commands(op, steps, publish)
        web = WebServer(
            cfg.host, cfg.port, commands.handle, lambda c: _hello(c, cfg), op.disconnected
        )
        try:
            web.start()
        except OSError as exc:
            log.error("console: cannot serve on %s:%d: %s", cfg.host, cfg.port, exc)
            return 2
        live.subscribe(node, web.send_frame)
        threading.Thread(target=steps.warm_up, name="console-warm-up", daemon=True).start()
        node.add_stat("pages", lambda: len(web.clients))
        node.add_stat("frames_sent", lambda: web.frames_sent)
        node.add_stat("frames_skipped", lambda: web.frames_skipped)
        log.info("console: open http://%s:%d/ in a browser", cfg.host, web.port)
        every = max(1, round(LOOP_HZ / cfg.rate_hz))
        for n in node.ticks(LOOP_HZ):
            op.tick()
            if n % every == 0 and web.clients:
                snap = live.snapshot()
                snap.update(operator=op.status(), step_running=steps.running, wall=time.time())
                snap["world_obstacles"] = steps.world_obstacles()
                web.broadcast(snap)
        commands.close()
        web.stop()
    return 0


def _hello(client, cfg: ConsoleSettings) -> dict:
    return {
        "type": "hello",
        "you": {"id": client.id, "name": client.name},
        "deadman_s": cfg.deadman_s,
    }


register, run = entry("console", ConsoleSettings, main)
