"""The Foxglove service: `ragno foxglove` serves the robot's keys live to the Foxglove app.

Every key under ragno/<robot>/ becomes a channel with its protobuf schema (channels.py),
plus the derived /tf, /body_pose and /scene; the Teleop panel's geometry_msgs/Twist
drives cmd/velocity (teleop.py), stopped when it stops publishing. See
services/foxglove/README.md.
"""

from __future__ import annotations

from dataclasses import dataclass

from ragno.config import ConfigError, Settings, param
from ragno.msgs import VelocityCommand, keys
from ragno.runtime.node import Node
from ragno.runtime.options import NodeOptions
from ragno.runtime.service import entry

LOOP_HZ = 20.0  # the teleop timeout's resolution and the app's clock updates
SDK_MISSING = (
    "ragno foxglove needs the foxglove-sdk package: pip install 'ragno[foxglove]' "
    "(make dev installs it)"
)


@dataclass
class FoxgloveSettings(Settings):
    host: str = param("127.0.0.1", help="address to serve on (0.0.0.0: every interface)")
    port: int = param(8765, min=0, max=65535, help="WebSocket port (0: any free one)")
    keys: str = param(
        "",
        help="key expressions to offer, comma separated, absolute or relative to "
        "ragno/<robot>/ (default: everything, **)",
    )
    derived_hz: float = param(
        30.0, min=0.0, max=1000.0, help="at most this rate of /tf, /body_pose (/scene half)"
    )
    derived: bool = param(True, help="serve /tf, /body_pose, /scene for the 3D panel")
    teleop: bool = param(True, help="accept the Teleop panel's Twist on --teleop-topic")
    teleop_topic: str = param("/cmd_vel", help="client topic teleop takes Twist from")
    timeout_s: float = param(
        1.5, min=0.1, max=30.0, help="stop the robot after this long without a Twist"
    )
    max_speed: float = param(0.15, min=0.0, max=0.5, help="m/s; faster Twists are scaled down")
    max_yaw_rate: float = param(0.6, min=0.0, max=3.0, help="rad/s; more is clipped")


def _teleop(node: Node, cfg: FoxgloveSettings, clock, warn):
    """The Teleop panel's Twist -> cmd/velocity, or None with --no-teleop."""
    from ragno.services.foxglove.teleop import Teleop, TeleopLimits

    if not cfg.teleop:
        return None
    vel = node.publisher(keys.CMD_VELOCITY)

    def send(vx: float, vy: float, wz: float) -> None:
        # Stamped on the stack's clock: a lockstep gait holds commands stamped later.
        vel.put(VelocityCommand(vx=vx, vy=vy, wz=wz), stamp=clock.now())

    limits = TeleopLimits(cfg.teleop_topic, cfg.timeout_s, cfg.max_speed, cfg.max_yaw_rate)
    teleop = Teleop(limits, send, warn)
    for name in ("accepted", "rejected", "timeouts"):
        node.add_stat(f"teleop_{name}", lambda n=name: getattr(teleop, n))
    return teleop


def main(cfg: FoxgloveSettings, opts: NodeOptions) -> int:
    try:
        import foxglove
    except ModuleNotFoundError:
        raise ConfigError(SDK_MISSING) from None
    from ragno.services.foxglove import server
    from ragno.services.foxglove.channels import Channels, key_exprs

    exprs = key_exprs(cfg.keys, opts.robot)  # a bad --keys fails before anything starts
    with Node("foxglove", opts, params=cfg) as node:
        context, clock = foxglove.Context(), server.StackClock()
        status = server.ClientStatus(node.log)
        chans = Channels(
            context, clock.now_ns, cfg.derived_hz if cfg.derived else None, node.log
        ).start()
        for name in ("forwarded", "unknown", "malformed", "derived_sent"):
            node.add_stat(name, lambda n=name: getattr(chans, n))
        teleop = _teleop(node, cfg, clock, status.warn)
        srv = status.server = server.start(
            context, cfg.host, cfg.port, f"ragno {opts.robot}", teleop
        )
        node.subscribe(keys.SIM_CLOCK, clock.on_clock)
        for expr in exprs:
            node.raw_subscriber(expr, chans.on_sample)
        node.log.info("Foxglove: ws://%s:%d (robot %s)", cfg.host, srv.port, opts.robot)
        try:
            for _ in node.ticks(LOOP_HZ):
                if teleop is not None and teleop.check():
                    node.log.info("teleop: no Twist for %.1f s, stopped", cfg.timeout_s)
                srv.broadcast_time(clock.now_ns())
        finally:
            if teleop is not None:
                teleop.release()  # leaving while driving: the robot stops
            srv.stop()
            chans.stop()
    return 0


register, run = entry("foxglove", FoxgloveSettings, main)
