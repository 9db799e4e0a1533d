"""What the bridge reports in health/bridge: its state, why, and its statistics."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ragno.msgs import Health
from ragno.robot.geometry import LEG_NAMES

if TYPE_CHECKING:
    from ragno.services.bridge.exchange import Bridge

OK, DEGRADED, ERROR = Health.STATE_OK, Health.STATE_DEGRADED, Health.STATE_ERROR
PARSER_ERRORS = ("crc_errors", "garbage_bytes", "length_errors", "type_errors", "value_errors")


@dataclass
class Counters:
    """The bridge's own counts (the link counts its frames, errors and timeouts)."""

    reconnects: int = 0
    refs_sent: int = 0
    refs_refused: int = 0  # a reference not sent: link down or configuration not verified
    conversion_rejects: int = 0  # a cmd/joints that would have made a bad frame
    commands_superseded: int = 0  # replaced by a newer command before it was sent
    naks: int = 0
    polls_skipped: int = 0
    measurements: int = 0


def register_stats(bridge: Bridge) -> None:
    """The stats of health/bridge; the link's are read from whichever link is current."""
    add, count = bridge.node.add_stat, bridge.count
    add("fps", lambda: bridge.link.rx_rate.rate())
    for name in PARSER_ERRORS:
        add(name, lambda n=name: getattr(bridge.link.parser, n))
    add("timeouts", lambda: bridge.link.timeouts)
    add("rtt_ms_p50", lambda: bridge.link.rtt_ms(0.5))
    add("rtt_ms_p99", lambda: bridge.link.rtt_ms(0.99))
    add("reconnects", lambda: count.reconnects)
    add("refs_sent", lambda: count.refs_sent)
    add("refs_refused", lambda: count.refs_refused)
    add("commands_rejected", bridge.commands_rejected)
    add("commands_superseded", lambda: count.commands_superseded)
    add("naks", lambda: count.naks)
    add("polls_skipped", lambda: count.polls_skipped)
    add("measurements", lambda: count.measurements)
    add("config_ok", lambda: float(bridge.config_ok))


def health(bridge: Bridge) -> tuple[int, str]:
    """The health state and detail, the worst cause first."""
    problem, device = bridge.problem, bridge.cfg.device
    if problem and problem[0] == ERROR:
        return problem
    if bridge.silent:
        # A fixed text (the time it fell silent), so health is not republished each poll.
        since = time.strftime("%H:%M:%S", time.localtime(bridge.last_measurement_wall))
        return DEGRADED, f"robot silent on {device}: no measurement since {since}; polling on"
    if problem:
        return problem
    if any(bridge.leg_faults):
        legs = ", ".join(n for n, f in zip(LEG_NAMES, bridge.leg_faults, strict=True) if f)
        return DEGRADED, f"leg controller link fault on {legs}: their joint readings are stale"
    if not bridge.config_ok:
        return DEGRADED, "checking the robot's configuration"
    return OK, f"{device} at {bridge.cfg.baud} baud"
