"""The bridge's handshake: VERSION, CONFIG, CONFIG_READ, and whether references may be sent.

The configuration is pushed on every connect and read back; only a read-back equal to
what was sent lets references leave the host (docs/bridge.md, "Connection life cycle").
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from ragno.services.bridge.throttle import ThrottledLog

from ragno.link import convert
from ragno.link import protocol as sp
from ragno.msgs import Health

DEGRADED, ERROR = Health.STATE_DEGRADED, Health.STATE_ERROR
# Differences named in the health detail; the rest are counted.
MISMATCHES_SHOWN = 3
# A configuration that keeps mismatching is retried often; its error is logged this often.
MISMATCH_LOG_PERIOD_S = 10.0

# (health state, why): what forbids references; None when the configuration is verified.
Problem = tuple[int, str] | None
Request = Callable[[Callable[[int], sp.Frame]], sp.Frame | None]


def mismatch(sent: sp.Frame, got: sp.Frame) -> str:
    """Which configuration values differ, for the health detail and the log."""
    diffs = []
    for name in ("offsets_us", "min_us", "max_us", "watchdog_ms"):
        a, b = getattr(sent, name), getattr(got, name)
        if isinstance(a, tuple):
            diffs += [
                f"{name}[{i}] {y} != {x}"
                for i, (x, y) in enumerate(zip(a, b, strict=True))
                if x != y
            ]
        elif a != b:
            diffs.append(f"{name} {b} != {a}")
    if got.config_crc != sp.config_crc(sent):
        diffs.append(f"config_crc 0x{got.config_crc:04X} != 0x{sp.config_crc(sent):04X}")
    hidden = len(diffs) - MISMATCHES_SHOWN
    more = f" (+{hidden} more)" if hidden > 0 else ""
    return "; ".join(diffs[:MISMATCHES_SHOWN]) + more


class Handshake:
    """Checks the robot's firmware and configuration through `request(make_frame)`, which
    sends the frame `make_frame(seq)` and returns its reply (None: no answer)."""

    def __init__(self, request: Request, log: ThrottledLog):
        self.request, self.throttled, self.log = request, log, log.log
        self._schema_warned = False

    def run(self, cal: convert.Calibration, watchdog_ms: int) -> Problem:
        """One handshake; None when the robot runs exactly our configuration."""
        vi = self.request(lambda s: sp.Version(seq=s))
        problem = self._check_version(vi)
        if problem is not None:
            return problem
        sent: dict[str, sp.Frame] = {}

        def make_config(seq: int) -> sp.Frame:
            sent["cfg"] = cal.config_frame(watchdog_ms, seq=seq)
            return sent["cfg"]

        problem = self._check_ack(self.request(make_config))
        if problem is not None:
            return problem
        data = self.request(lambda s: sp.ConfigRead(seq=s))
        problem = self._check_read_back(sent["cfg"], data)
        if problem is not None:
            return problem
        self.log.info(
            "configuration verified (crc 0x%04X, watchdog %d ms, firmware %d.%d.%d)",
            data.config_crc,
            data.watchdog_ms,
            vi.fw_major,
            vi.fw_minor,
            vi.fw_patch,
        )
        return None

    def _check_version(self, vi: sp.Frame | None) -> Problem:
        if not isinstance(vi, sp.VersionInfo):
            return (DEGRADED, "robot does not answer VERSION; references refused")
        if vi.protocol != sp.PROTOCOL_VERSION:
            why = (
                f"firmware speaks protocol v{vi.protocol}, the bridge "
                f"v{sp.PROTOCOL_VERSION}; references refused"
            )
            self.log.error("%s", why)
            return (ERROR, why)
        # Another schema CRC with the same protocol version: the spec's text changed, not
        # its layout, so a warning (once) and no refusal.
        if vi.schema_crc != sp.SCHEMA_CRC and not self._schema_warned:
            self._schema_warned = True
            self.log.warning(
                "firmware %d.%d.%d was built from another serial_protocol.yaml "
                "(schema 0x%04X, bridge 0x%04X)",
                vi.fw_major,
                vi.fw_minor,
                vi.fw_patch,
                vi.schema_crc,
                sp.SCHEMA_CRC,
            )
        return None

    def _check_ack(self, ack: sp.Frame | None) -> Problem:
        if isinstance(ack, sp.Nak):
            why = (
                f"robot refused the configuration ({sp.NakCode(ack.code).name}); references refused"
            )
            self.log.error("%s", why)
            return (ERROR, why)
        if not isinstance(ack, sp.Ack):
            return (DEGRADED, "robot does not acknowledge CONFIG; references refused")
        return None

    def _check_read_back(self, sent: sp.Frame, data: sp.Frame | None) -> Problem:
        if not isinstance(data, sp.ConfigData):
            return (DEGRADED, "robot does not answer CONFIG_READ; references refused")
        if not sp.config_matches(sent, data):
            why = f"configuration mismatch after push: {mismatch(sent, data)}; references refused"
            self.throttled.every("mismatch", MISMATCH_LOG_PERIOD_S, logging.ERROR, "%s", why)
            return (ERROR, why)
        return None
