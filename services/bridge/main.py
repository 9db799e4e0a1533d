"""The bridge service: the robot contract (cmd/joints in, state/* out) over the serial link to the real robot.

One loop owns the link (`services/bridge/link.py`); a reader thread hands it the
frames. On connect it checks the firmware's protocol version, pushes the configuration
(CONFIG) and reads it back (CONFIG_READ): until the read-back matches, health is ERROR
and no reference leaves the host. Then it polls at `poll_rate_hz` (STATE_REQUEST ->
MEASUREMENT -> state/joints, state/contacts, state/imu, as the sim publishes them) and
turns each valid cmd/joints into one SET_REFS (HOLD / RELAX for hold / relax). A
missing or vanished device is retried with backoff, a silent robot degrades health and
is polled on, garbage is skipped by the parser and counted. docs/bridge.md has it all.
"""

from __future__ import annotations

import logging
import queue
import time
from dataclasses import dataclass

import numpy as np
from ragno.services.bridge.link import DeviceMissing, LinkError, SerialLink

from ragno.config import ConfigError, Settings, param
from ragno.link import convert
from ragno.link import protocol as sp
from ragno.msgs import FootContacts, Health, Imu, JointCommand, JointState, keys
from ragno.robot.geometry import LEG_NAMES
from ragno.runtime.node import Node, NodeOptions
from ragno.runtime.service import entry

OK, DEGRADED, ERROR = Health.STATE_OK, Health.STATE_DEGRADED, Health.STATE_ERROR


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


def _mismatch(sent: sp.Frame, got: sp.Frame) -> str:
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
    more = f" (+{len(diffs) - 3} more)" if len(diffs) > 3 else ""
    return "; ".join(diffs[:3]) + more


class Bridge:
    """The bridge's state and loop (one thread; the link's reader feeds `self.events`)."""

    def __init__(self, cfg: BridgeSettings, node: Node, cal: convert.Calibration):
        self.cfg, self.node, self.cal, self.log = cfg, node, cal, node.log
        self.link = SerialLink(cfg.device, cfg.baud, on_frame=self._on_frame)
        self.events: queue.Queue = queue.Queue()
        self._cmd: JointCommand | None = None
        self.connected_once = False
        self.config_ok = False
        self.problem: tuple[int, str] | None = None  # (health state, why) of the handshake
        self.next_handshake = 0.0
        self.consecutive_timeouts = 0
        self.last_measurement = 0.0
        self.last_measurement_wall = time.time()
        self.reconnects = 0
        self.refs_sent = 0
        self.refs_refused = 0
        self.conversion_rejects = 0
        self.naks = 0
        self.polls_skipped = 0
        self.superseded = 0  # commands replaced by a newer one before sending
        self.measurements = 0
        self.leg_faults: list[bool] = [False] * sp.NUM_LEGS
        self.cmd_seq_of = [0] * 256  # serial seq of a SET_REFS -> JointCommand seq
        self.last_cmd_at: float | None = None
        self._q_prev: np.ndarray | None = None
        self._t_prev = 0.0
        self._vel = np.zeros(sp.NUM_SERVOS)
        self.gyro_bias = convert.GyroBias(cfg.gyro_bias_samples)
        self._last_log: dict[str, float] = {}
        self._schema_warned = False

    # -- helpers --------------------------------------------------------------------
    def _log_every(self, key: str, period: float, level: int, msg: str, *args) -> None:
        now = time.monotonic()
        if now - self._last_log.get(key, -1e9) >= period:
            self._last_log[key] = now
            self.log.log(level, msg, *args)

    def commands_rejected(self) -> int:
        return (
            self.node.rejected.get(keys.CMD_JOINTS.expr(self.node.robot), 0)
            + self.conversion_rejects
        )

    def register_stats(self) -> None:
        add = self.node.add_stat
        add("fps", lambda: self.link.rx_rate.rate())
        for name in ("crc_errors", "garbage_bytes", "length_errors", "type_errors", "value_errors"):
            add(name, lambda n=name: getattr(self.link.parser, n))
        add("timeouts", lambda: self.link.timeouts)
        add("rtt_ms_p50", lambda: self.link.rtt_ms(0.5))
        add("rtt_ms_p99", lambda: self.link.rtt_ms(0.99))
        add("reconnects", lambda: self.reconnects)
        add("refs_sent", lambda: self.refs_sent)
        add("refs_refused", lambda: self.refs_refused)
        add("commands_rejected", self.commands_rejected)
        add("commands_superseded", lambda: self.superseded)
        add("naks", lambda: self.naks)
        add("polls_skipped", lambda: self.polls_skipped)
        add("measurements", lambda: self.measurements)
        add("config_ok", lambda: float(self.config_ok))

    # -- inputs ---------------------------------------------------------------------
    def on_command(self, msg: JointCommand) -> None:
        """Zenoh thread: keep only the newest command (a late reference is worthless)."""
        if self._cmd is not None:
            self.superseded += 1
        self._cmd = msg
        self.events.put(("cmd",))

    def _on_frame(self, frame: sp.Frame, rtt: float | None) -> None:
        if isinstance(frame, sp.Measurement):
            self.events.put(("meas", frame, rtt, self.node.now()))
        elif isinstance(frame, sp.Nak) and rtt is None:
            self.events.put(("nak", frame))

    # -- connection -----------------------------------------------------------------
    def connect(self, delay: float) -> float:
        """One attempt to open the device; returns the next backoff delay (0 on success)."""
        try:
            self.link.open()
        except LinkError as exc:
            what = "not found" if isinstance(exc, DeviceMissing) else "cannot be opened"
            self.node.set_health(ERROR, f"{exc}; retrying every <= {self.cfg.reconnect_max_s:g} s")
            self._log_every(
                "open",
                5.0,
                logging.WARNING,
                "%s; retrying (device %s, next try in %.2f s)",
                exc,
                what,
                delay,
            )
            self.node.sleep(delay)
            return min(self.cfg.reconnect_max_s, max(delay, self.cfg.reconnect_min_s) * 2)
        self.on_connected()
        return 0.0

    def on_connected(self) -> None:
        if self.connected_once:
            self.reconnects += 1
        self.connected_once = True
        self._last_log.pop("open", None)
        self.log.info("connected to %s at %d baud", self.cfg.device, self.cfg.baud)
        self.config_ok, self.problem, self.next_handshake = False, None, 0.0
        self.consecutive_timeouts = 0
        self.last_measurement, self.last_measurement_wall = time.monotonic(), time.time()
        self.gyro_bias.reset()
        self._q_prev = None

    def on_lost(self) -> None:
        reason = self.link.lost_reason or "closed"
        self.log.warning("link to %s lost (%s); reconnecting", self.cfg.device, reason)
        self.node.set_health(ERROR, f"link to {self.cfg.device} lost ({reason}); reconnecting")
        self.link.close()
        self.config_ok = False

    def _request(self, make, tries: int = 3) -> sp.Frame | None:
        timeout = self.cfg.timeout_ms / 1000.0
        for _ in range(tries):
            if self.link.lost or self.node.stopping:
                return None
            try:
                reply = self.link.request(make(self.link.next_seq()), timeout)
            except LinkError:
                return None
            if not (isinstance(reply, sp.Nak) and reply.code == sp.NakCode.BUSY):
                if reply is not None:
                    return reply
            else:
                self.node.sleep(0.1)  # EEPROM still busy with a previous write
        return None

    def handshake(self) -> None:
        """VERSION, CONFIG, CONFIG_READ; sets config_ok or the problem that forbids references."""
        self.config_ok = False
        self.next_handshake = time.monotonic() + self.cfg.config_retry_s
        vi = self._request(lambda s: sp.Version(seq=s))
        if not isinstance(vi, sp.VersionInfo):
            self.problem = (DEGRADED, "robot does not answer VERSION; references refused")
            return
        if vi.protocol != sp.PROTOCOL_VERSION:
            self.problem = (
                ERROR,
                f"firmware speaks protocol v{vi.protocol}, the bridge "
                f"v{sp.PROTOCOL_VERSION}; references refused",
            )
            self.log.error("%s", self.problem[1])
            return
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
        sent = {}

        def make_config(seq: int) -> sp.Frame:
            sent["cfg"] = self.cal.config_frame(self.cfg.watchdog_ms, seq=seq)
            return sent["cfg"]

        ack = self._request(make_config)
        if isinstance(ack, sp.Nak):
            self.problem = (
                ERROR,
                f"robot refused the configuration "
                f"({sp.NakCode(ack.code).name}); references refused",
            )
            self.log.error("%s", self.problem[1])
            return
        if not isinstance(ack, sp.Ack):
            self.problem = (DEGRADED, "robot does not acknowledge CONFIG; references refused")
            return
        data = self._request(lambda s: sp.ConfigRead(seq=s))
        if not isinstance(data, sp.ConfigData):
            self.problem = (DEGRADED, "robot does not answer CONFIG_READ; references refused")
            return
        if not sp.config_matches(sent["cfg"], data):
            self.problem = (
                ERROR,
                f"configuration mismatch after push: {_mismatch(sent['cfg'], data)}"
                "; references refused",
            )
            self._log_every("mismatch", 10.0, logging.ERROR, "%s", self.problem[1])
            return
        self.config_ok, self.problem = True, None
        self.log.info(
            "configuration verified (crc 0x%04X, watchdog %d ms, firmware %d.%d.%d)",
            data.config_crc,
            data.watchdog_ms,
            vi.fw_major,
            vi.fw_minor,
            vi.fw_patch,
        )

    # -- orders ---------------------------------------------------------------------
    def send_command(self) -> None:
        cmd, self._cmd = self._cmd, None
        if cmd is None:
            return
        self.last_cmd_at = time.monotonic()
        if not (self.link.is_open and not self.link.lost and self.config_ok):
            self.refs_refused += 1
            why = self.problem[1] if self.problem else "link not ready"
            self._log_every("refused", 2.0, logging.WARNING, "reference refused: %s", why)
            return
        try:
            if cmd.hold and cmd.relax:
                raise convert.ConversionError("hold and relax at once")
            if cmd.hold:
                frame = sp.Hold(seq=self.link.next_seq())
            elif cmd.relax:
                frame = sp.Relax(seq=self.link.next_seq())
            else:
                pulses, modes = convert.command_to_refs(cmd, self.cal)
                frame = sp.SetRefs(pulses_us=pulses, modes=modes, seq=self.link.next_seq())
        except (convert.ConversionError, sp.ProtocolError) as exc:
            self.conversion_rejects += 1
            self._log_every(
                "reject", 1.0, logging.WARNING, "cmd/joints rejected, nothing sent: %s", exc
            )
            return
        try:
            self.link.send(frame)
        except LinkError:
            self.refs_refused += 1
            return
        if isinstance(frame, sp.SetRefs):
            self.cmd_seq_of[frame.seq] = cmd.header.seq
        self.refs_sent += 1

    def poll(self) -> None:
        n = self.link.expire(self.cfg.timeout_ms / 1000.0)
        self.consecutive_timeouts += n
        # A slow link must not pile requests up (the master would drop replies:
        # TX_OVERFLOW): at most max_in_flight out; the poll resumes as answers come.
        if self.link.in_flight(sp.StateRequest) >= self.cfg.max_in_flight:
            self.polls_skipped += 1
            return
        try:
            self.link.send(sp.StateRequest(seq=self.link.next_seq()))
        except LinkError:
            pass

    # -- state ----------------------------------------------------------------------
    def on_measurement(self, m: sp.Frame, stamp: float) -> None:
        now = time.monotonic()
        if self.silent:
            self.log.info(
                "robot answers again after %.0f ms; re-checking its configuration",
                1000 * (now - self.last_measurement),
            )
            self.next_handshake, self.config_ok = 0.0, False  # it may have rebooted
        self.consecutive_timeouts = 0
        self.last_measurement, self.last_measurement_wall = now, time.time()
        self.measurements += 1
        self.leg_faults = list(m.leg_faults)
        if m.status & sp.Status.CONFIG_DEFAULT and self.config_ok:
            self.log.warning("robot runs its default configuration (rebooted?); pushing again")
            self.next_handshake, self.config_ok = 0.0, False
        q = convert.pots_to_angles(m.pots, self.cal)
        if self._q_prev is not None and stamp > self._t_prev:
            # Finite difference of 0.13 deg steps is noisy: smooth it a little.
            self._vel = 0.5 * self._vel + 0.5 * (q - self._q_prev) / (stamp - self._t_prev)
        self._q_prev, self._t_prev = q, stamp
        # The firmware's own command watchdog (only servo orders re-arm it, so it trips
        # when the controller dies even though the bridge keeps polling). No host-side
        # estimate: it would report a trip the robot never had, and hide whether it had.
        watchdog = bool(m.status & sp.Status.WATCHDOG)
        flags = (
            int(m.errors)
            | sum(1 << (8 + i) for i, f in enumerate(m.leg_faults) if f)
            | int(m.status) << 16
        )
        js = JointState(
            position=q.tolist(),
            velocity=self._vel.tolist(),
            blocked=list(m.blocked),
            watchdog_tripped=watchdog,
            error_flags=flags,
            command_seq=self.cmd_seq_of[m.refs_seq],
            commands_rejected=self.commands_rejected(),
        )
        self.pub_joints.put(js, stamp=stamp)
        self.pub_contacts.put(FootContacts(contact=list(m.foot_switches)), stamp=stamp)
        ax, ay = convert.accel_to_si(m.accel_x, m.accel_y, self.cal)
        roll, pitch = convert.inclination(ax, ay)
        raw_rate = convert.gyro_to_si(m.gyro, self.cal)
        self.gyro_bias.update(raw_rate)
        self.pub_imu.put(
            Imu(
                accel_x=ax,
                accel_y=ay,
                gyro_z=raw_rate - self.gyro_bias.bias,
                roll=roll,
                pitch=pitch,
            ),
            stamp=stamp,
        )
        if m.errors & ~sp.Errors.WATCHDOG_TRIPPED:
            self._log_every(
                "fw-errors", 5.0, logging.WARNING, "firmware reports %s", sp.Errors(m.errors)
            )

    @property
    def silent(self) -> bool:
        return self.consecutive_timeouts >= self.cfg.silent_after

    def update_health(self) -> None:
        if self.problem and self.problem[0] == ERROR:
            self.node.set_health(ERROR, self.problem[1])
        elif self.silent:
            # A fixed text (the time it fell silent), so health is not republished each poll.
            since = time.strftime("%H:%M:%S", time.localtime(self.last_measurement_wall))
            self.node.set_health(
                DEGRADED,
                f"robot silent on {self.cfg.device}: no measurement since {since}; polling on",
            )
        elif self.problem:
            self.node.set_health(*self.problem)
        elif any(self.leg_faults):
            legs = ", ".join(n for n, f in zip(LEG_NAMES, self.leg_faults, strict=True) if f)
            self.node.set_health(
                DEGRADED, f"leg controller link fault on {legs}: their joint readings are stale"
            )
        elif not self.config_ok:
            self.node.set_health(DEGRADED, "checking the robot's configuration")
        else:
            self.node.set_health(OK, f"{self.cfg.device} at {self.cfg.baud} baud")

    # -- the loop -------------------------------------------------------------------
    def run(self) -> None:
        node = self.node
        self.pub_joints = node.publisher(keys.STATE_JOINTS)
        self.pub_contacts = node.publisher(keys.STATE_CONTACTS)
        self.pub_imu = node.publisher(keys.STATE_IMU)
        node.subscribe(keys.CMD_JOINTS, self.on_command)
        self.register_stats()
        node.ready()
        if self.link.is_open:
            self.on_connected()
        delay = self.cfg.reconnect_min_s
        next_poll = time.monotonic()
        while not node.stopping:
            if not self.link.is_open:
                self.drain()
                delay = self.connect(delay) or self.cfg.reconnect_min_s
                next_poll = time.monotonic()
                continue
            if self.link.lost:
                self.on_lost()
                continue
            if not self.config_ok and time.monotonic() >= self.next_handshake:
                self.handshake()
                self.update_health()
            timeout = next_poll - time.monotonic()
            try:
                ev = self.events.get(timeout=max(0.0, timeout)) if timeout > 0 else None
            except queue.Empty:
                ev = None
            if ev is not None:
                self.handle(ev)
            if time.monotonic() >= next_poll:
                self.poll()
                self.update_health()
                period = 1.0 / self.cfg.poll_rate_hz
                next_poll += period
                if next_poll < time.monotonic() - period:  # fell behind: no bursts
                    next_poll = time.monotonic() + period
        self.shutdown()

    def handle(self, ev: tuple) -> None:
        if ev[0] == "cmd":
            self.send_command()
        elif ev[0] == "meas":
            self.on_measurement(ev[1], ev[3])
        elif ev[0] == "nak":
            self.naks += 1
            nak = ev[1]
            name = sp.FRAME_TYPES[nak.order].NAME if nak.order in sp.FRAME_TYPES else nak.order
            self._log_every(
                "nak",
                2.0,
                logging.WARNING,
                "robot refused %s seq %d: %s",
                name,
                nak.seq,
                sp.NakCode(nak.code).name,
            )
        elif ev[0] == "params":
            self.apply_params(ev[1], ev[2])

    def drain(self) -> None:
        """While disconnected: refuse (and count) commands, apply parameter changes."""
        while True:
            try:
                ev = self.events.get_nowait()
            except queue.Empty:
                return
            if ev[0] != "meas":
                self.handle(ev)

    def shutdown(self) -> None:
        if self.link.is_open and not self.link.lost and self.config_ok:
            try:  # leave the robot standing still rather than waiting for its watchdog
                self.link.send(sp.Hold(seq=self.link.next_seq()), expect=False)
            except LinkError:
                pass
        self.link.close()

    def on_params(self, new: Settings) -> None:
        """Queryable thread: check the change (a bad calibration file is refused), then
        hand it to the loop, which owns the link."""
        assert isinstance(new, BridgeSettings)
        try:
            cal = (
                convert.Calibration.load(new.calibration)
                if new.calibration != self.cfg.calibration
                else self.cal
            )
        except convert.ConversionError as exc:
            raise ConfigError(str(exc)) from None
        self.events.put(("params", new, cal))

    def apply_params(self, new: BridgeSettings, cal: convert.Calibration) -> None:
        """Loop thread: reconnect or re-check the configuration as the change requires."""
        relink = (new.device, new.baud) != (self.cfg.device, self.cfg.baud)
        recheck = relink or cal is not self.cal or new.watchdog_ms != self.cfg.watchdog_ms
        self.cfg, self.cal = new, cal
        if relink:
            self.link.close()
            self.link = SerialLink(new.device, new.baud, on_frame=self._on_frame)
            self.register_stats()
        elif recheck:
            self.config_ok, self.next_handshake = False, 0.0


def main(cfg: BridgeSettings, opts: NodeOptions) -> int:
    try:
        cal = convert.Calibration.load(cfg.calibration)
    except convert.ConversionError as exc:
        raise ConfigError(str(exc)) from None
    link_first = None
    if not cfg.wait:
        link_first = SerialLink(cfg.device, cfg.baud)
        try:
            link_first.open()
        except LinkError as exc:
            raise ConfigError(f"{exc} (--no-wait: not retrying)") from None
    with Node("bridge", opts, params=cfg) as node:
        bridge = Bridge(cfg, node, cal)
        if link_first is not None:
            link_first.on_frame = bridge._on_frame
            bridge.link = link_first
        node.on_params(bridge.on_params)
        try:
            bridge.run()
        finally:
            bridge.link.close()
    return 0


register, run = entry("bridge", BridgeSettings, main)
