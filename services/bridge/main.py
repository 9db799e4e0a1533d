"""The bridge service: the robot contract (cmd/joints in, state/* out) over the serial link.

The loop (`exchange.py`) owns the link (`link.py`); no reference leaves the host until
the robot's configuration is verified (`handshake.py`); each MEASUREMENT becomes the
three state messages (`state.py`). docs/bridge.md has it all.
"""

from __future__ import annotations

from dataclasses import dataclass

from ragno.services.bridge.exchange import Bridge, Outputs, load_calibration, open_now
from ragno.services.bridge.simclock import follow_sim_clock

from ragno.config import Settings, param
from ragno.link import protocol as sp
from ragno.msgs import keys
from ragno.runtime.node import Node
from ragno.runtime.options import NodeOptions
from ragno.runtime.priority import ROBOT
from ragno.runtime.service import entry


@dataclass
class BridgeSettings(Settings):
    device: str = param(
        "/dev/rfcomm0",
        help="serial device or pyserial URL "
        "(/dev/rfcomm0, /dev/ttyUSB0, a pty path, socket://host:port, loop://)",
    )
    baud: int = param(sp.BAUD, min=1200, max=4_000_000, help="baud rate (8N1)")
    poll_rate_hz: float = param(50.0, min=1.0, max=500.0, help="STATE_REQUEST rate")
    timeout_ms: float = param(
        100.0, min=1.0, max=5000.0, help="a reply later than this counts as a timeout"
    )
    max_in_flight: int = param(
        2,
        min=1,
        max=8,
        help="STATE_REQUESTs awaiting their answer "
        "at most; a poll is skipped while that many are out",
    )
    watchdog_ms: int = param(
        sp.WATCHDOG_DEFAULT_MS,
        min=20,
        max=10000,
        help="firmware command watchdog, pushed with CONFIG",
    )
    calibration: str | None = param(
        None,
        help="YAML calibration file: servo offsets and "
        "limits, pot, accelerometer and gyro scales (docs/bridge.md)",
    )
    wait: bool = param(True, help="device missing at start: wait and retry (--no-wait: exit 2)")
    reconnect_min_s: float = param(0.25, min=0.01, max=60.0, help="first reconnect delay")
    reconnect_max_s: float = param(5.0, min=0.01, max=600.0, help="reconnect backoff ceiling")
    silent_after: int = param(
        3, min=1, max=1000, help="consecutive timeouts before the robot counts as silent"
    )
    config_retry_s: float = param(
        2.0, min=0.05, max=600.0, help="retry a failed or mismatched configuration this often"
    )
    gyro_bias_samples: int = param(
        0,
        min=0,
        max=100000,
        help="estimate the gyro bias from this many readings after connect (robot still; 0: off)",
    )
    clock: str = param(
        "wall",
        choices=("wall", "sim"),
        help="stamp measurements on the wall clock (a robot) or on sim/clock (the hil profile)",
    )


def main(cfg: BridgeSettings, opts: NodeOptions) -> int:
    cal = load_calibration(cfg.calibration)
    first_link = None if cfg.wait else open_now(cfg.device, cfg.baud)
    with Node("bridge", opts, params=cfg) as node:
        if cfg.clock == "sim":
            follow_sim_clock(node)
        outputs = Outputs(
            joints=node.publisher(keys.STATE_JOINTS),
            contacts=node.publisher(keys.STATE_CONTACTS),
            imu=node.publisher(keys.STATE_IMU),
        )
        bridge = Bridge(cfg, node, cal, outputs, link=first_link)
        node.subscribe(keys.CMD_JOINTS, bridge.on_command)
        node.on_params(bridge.on_params)
        try:
            bridge.run()
        finally:
            bridge.link.close()
    return 0


register, run = entry("bridge", BridgeSettings, main, priority=ROBOT)
