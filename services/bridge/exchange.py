"""The bridge's loop: it owns the serial link; connects, polls, sends orders, reconnects, reports.

One thread runs `Bridge.run`; the link's reader thread and the Zenoh callbacks hand it
work through `events` (a measurement, a NAK, a new command, new parameters), so only
this thread touches the link's orders and the bridge's state.
"""

from __future__ import annotations

import logging
import queue
import time
from typing import TYPE_CHECKING, NamedTuple

from ragno.services.bridge.handshake import Handshake, Problem
from ragno.services.bridge.health import ERROR, Counters, health, register_stats
from ragno.services.bridge.link import DeviceMissing, LinkError, SerialLink
from ragno.services.bridge.state import StateReader
from ragno.services.bridge.throttle import ThrottledLog

from ragno.config import ConfigError
from ragno.link import convert
from ragno.link import protocol as sp
from ragno.msgs import JointCommand, keys
from ragno.runtime.endpoints import Publisher
from ragno.runtime.node import Node

if TYPE_CHECKING:
    from ragno.services.bridge.main import BridgeSettings

REQUEST_TRIES = 3  # a handshake order unanswered this often counts as unanswered
BUSY_RETRY_S = 0.1  # a BUSY NAK: the EEPROM is still writing; ask again after this
# At most one log line per cause and period while the cause lasts.
OPEN_LOG_S, REFUSED_LOG_S, REJECT_LOG_S, NAK_LOG_S, FW_ERRORS_LOG_S = 5.0, 2.0, 1.0, 2.0, 5.0


def load_calibration(path: str | None) -> convert.Calibration:
    """The calibration file (None: the defaults); a file that does not load is a ConfigError."""
    try:
        return convert.Calibration.load(path)
    except convert.ConversionError as exc:
        raise ConfigError(str(exc)) from None


def open_now(device: str, baud: int) -> SerialLink:
    """--no-wait: the device must be there before the service touches Zenoh (else exit 2)."""
    link = SerialLink(device, baud)
    try:
        link.open()
    except LinkError as exc:
        raise ConfigError(f"{exc} (--no-wait: not retrying)") from None
    return link


class Outputs(NamedTuple):
    """The publishers of the three state keys."""

    joints: Publisher
    contacts: Publisher
    imu: Publisher


class Bridge:
    """The bridge's state and loop (one thread; the link's reader feeds `self.events`)."""

    def __init__(
        self,
        cfg: BridgeSettings,
        node: Node,
        cal: convert.Calibration,
        outputs: Outputs,
        link: SerialLink | None = None,
    ):
        self.cfg, self.node, self.cal, self.out = cfg, node, cal, outputs
        self.log, self.throttled = node.log, ThrottledLog(node.log)
        self.link = link or SerialLink(cfg.device, cfg.baud)
        self.link.on_frame = self._on_frame
        self.handshaker = Handshake(self._request, self.throttled)
        self.reader = StateReader(cfg.gyro_bias_samples)
        self.events: queue.Queue = queue.Queue()
        self._cmd: JointCommand | None = None
        self.connected_once = False
        self.config_ok = False
        self.problem: Problem = None
        self.next_handshake = 0.0
        self.consecutive_timeouts = 0
        self.last_measurement = 0.0
        self.last_measurement_wall = time.time()
        self.count = Counters()
        self.leg_faults: list[bool] = [False] * sp.NUM_LEGS
        self.cmd_seq_of = [0] * 256  # serial seq of a SET_REFS -> JointCommand seq

    def commands_rejected(self) -> int:
        """Malformed cmd/joints: dropped on decode, or refused when converted."""
        rejected = self.node.rejected.get(keys.CMD_JOINTS.expr(self.node.robot), 0)
        return rejected + self.count.conversion_rejects

    # -- inputs (other threads) -----------------------------------------------------
    def on_command(self, msg: JointCommand) -> None:
        """Zenoh thread: keep only the newest command (a late reference is worthless)."""
        if self._cmd is not None:
            self.count.commands_superseded += 1
        self._cmd = msg
        self.events.put(("cmd",))

    def _on_frame(self, frame: sp.Frame, rtt: float | None) -> None:
        if isinstance(frame, sp.Measurement):
            self.events.put(("meas", frame, self.node.now()))
        elif isinstance(frame, sp.Nak) and rtt is None:
            self.events.put(("nak", frame))

    def on_params(self, new: BridgeSettings) -> None:
        """Queryable thread: check the change (a bad calibration file is refused), then
        hand it to the loop, which owns the link."""
        changed = new.calibration != self.cfg.calibration
        cal = load_calibration(new.calibration) if changed else self.cal
        self.events.put(("params", new, cal))

    # -- connection -----------------------------------------------------------------
    def connect(self, delay: float) -> float:
        """One attempt to open the device; returns the next backoff delay (0 on success)."""
        try:
            self.link.open()
        except LinkError as exc:
            what = "not found" if isinstance(exc, DeviceMissing) else "cannot be opened"
            self.node.set_health(ERROR, f"{exc}; retrying every <= {self.cfg.reconnect_max_s:g} s")
            self.throttled.every(
                "open",
                OPEN_LOG_S,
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
            self.count.reconnects += 1
        self.connected_once = True
        self.throttled.forget("open")
        self.log.info("connected to %s at %d baud", self.cfg.device, self.cfg.baud)
        self.config_ok, self.problem, self.next_handshake = False, None, 0.0
        self.consecutive_timeouts = 0
        self.last_measurement, self.last_measurement_wall = time.monotonic(), time.time()
        self.reader.reset()

    def on_lost(self) -> None:
        reason = self.link.lost_reason or "closed"
        self.log.warning("link to %s lost (%s); reconnecting", self.cfg.device, reason)
        self.node.set_health(ERROR, f"link to {self.cfg.device} lost ({reason}); reconnecting")
        self.link.close()
        self.config_ok = False

    def _request(self, make) -> sp.Frame | None:
        """Send the order `make(seq)` and wait for its reply, a few tries (None: none came)."""
        timeout = self.cfg.timeout_ms / 1000.0
        for _ in range(REQUEST_TRIES):
            if self.link.lost or self.node.stopping:
                return None
            try:
                reply = self.link.request(make(self.link.next_seq()), timeout)
            except LinkError:
                return None
            if isinstance(reply, sp.Nak) and reply.code == sp.NakCode.BUSY:
                self.node.sleep(BUSY_RETRY_S)
            elif reply is not None:
                return reply
        return None

    def handshake(self) -> None:
        """Sets config_ok, or the problem that forbids references; retried every
        config_retry_s until it passes."""
        self.config_ok = False
        self.next_handshake = time.monotonic() + self.cfg.config_retry_s
        self.problem = self.handshaker.run(self.cal, self.cfg.watchdog_ms)
        self.config_ok = self.problem is None

    # -- orders ---------------------------------------------------------------------
    def _order(self, cmd: JointCommand) -> sp.Frame:
        """The frame for a command; ConversionError / ProtocolError if it would be a bad one."""
        if cmd.hold and cmd.relax:
            raise convert.ConversionError("hold and relax at once")
        if cmd.hold:
            return sp.Hold(seq=self.link.next_seq())
        if cmd.relax:
            return sp.Relax(seq=self.link.next_seq())
        pulses, modes = convert.command_to_refs(cmd, self.cal)
        return sp.SetRefs(pulses_us=pulses, modes=modes, seq=self.link.next_seq())

    def send_command(self) -> None:
        cmd, self._cmd = self._cmd, None
        if cmd is None:
            return
        if not (self.link.is_open and not self.link.lost and self.config_ok):
            self.count.refs_refused += 1
            why = self.problem[1] if self.problem else "link not ready"
            self.throttled.every(
                "refused", REFUSED_LOG_S, logging.WARNING, "reference refused: %s", why
            )
            return
        try:
            frame = self._order(cmd)
        except (convert.ConversionError, sp.ProtocolError) as exc:
            self.count.conversion_rejects += 1
            self.throttled.every(
                "reject",
                REJECT_LOG_S,
                logging.WARNING,
                "cmd/joints rejected, nothing sent: %s",
                exc,
            )
            return
        try:
            self.link.send(frame)
        except LinkError:
            self.count.refs_refused += 1
            return
        if isinstance(frame, sp.SetRefs):
            self.cmd_seq_of[frame.seq] = cmd.header.seq
        self.count.refs_sent += 1

    def poll(self) -> None:
        self.consecutive_timeouts += self.link.expire(self.cfg.timeout_ms / 1000.0)
        # A slow link must not pile requests up (the master would drop replies:
        # TX_OVERFLOW): at most max_in_flight out; the poll resumes as answers come.
        if self.link.in_flight(sp.StateRequest) >= self.cfg.max_in_flight:
            self.count.polls_skipped += 1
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
        self.count.measurements += 1
        self.leg_faults = list(m.leg_faults)
        if m.status & sp.Status.CONFIG_DEFAULT and self.config_ok:
            self.log.warning("robot runs its default configuration (rebooted?); pushing again")
            self.next_handshake, self.config_ok = 0.0, False
        seq = self.cmd_seq_of[m.refs_seq]
        self.out.joints.put(
            self.reader.joints(m, stamp, self.cal, seq, self.commands_rejected()), stamp=stamp
        )
        self.out.contacts.put(self.reader.contacts(m), stamp=stamp)
        self.out.imu.put(self.reader.imu(m, self.cal), stamp=stamp)
        if m.errors & ~sp.Errors.WATCHDOG_TRIPPED:
            self.throttled.every(
                "fw-errors",
                FW_ERRORS_LOG_S,
                logging.WARNING,
                "firmware reports %s",
                sp.Errors(m.errors),
            )

    @property
    def silent(self) -> bool:
        return self.consecutive_timeouts >= self.cfg.silent_after

    def update_health(self) -> None:
        self.node.set_health(*health(self))

    # -- the loop -------------------------------------------------------------------
    def run(self) -> None:
        register_stats(self)
        self.node.ready()
        if self.link.is_open:
            self.on_connected()
        delay = self.cfg.reconnect_min_s
        next_poll = time.monotonic()
        while not self.node.stopping:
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
            self._wait_for_event(next_poll)
            if time.monotonic() >= next_poll:
                self.poll()
                self.update_health()
                next_poll = self._next_poll(next_poll)
        self.shutdown()

    def _wait_for_event(self, until: float) -> None:
        """Handle at most one event, waiting for it until `until` (the next poll)."""
        timeout = until - time.monotonic()
        try:
            ev = self.events.get(timeout=max(0.0, timeout)) if timeout > 0 else None
        except queue.Empty:
            ev = None
        if ev is not None:
            self.handle(ev)

    def _next_poll(self, last: float) -> float:
        period = 1.0 / self.cfg.poll_rate_hz
        if last + period < time.monotonic() - period:  # fell behind: no bursts
            return time.monotonic() + period
        return last + period

    def handle(self, ev: tuple) -> None:
        if ev[0] == "cmd":
            self.send_command()
        elif ev[0] == "meas":
            self.on_measurement(ev[1], ev[2])
        elif ev[0] == "nak":
            self.on_nak(ev[1])
        elif ev[0] == "params":
            self.apply_params(ev[1], ev[2])

    def on_nak(self, nak: sp.Frame) -> None:
        self.count.naks += 1
        name = sp.FRAME_TYPES[nak.order].NAME if nak.order in sp.FRAME_TYPES else nak.order
        self.throttled.every(
            "nak",
            NAK_LOG_S,
            logging.WARNING,
            "robot refused %s seq %d: %s",
            name,
            nak.seq,
            sp.NakCode(nak.code).name,
        )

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

    def apply_params(self, new: BridgeSettings, cal: convert.Calibration) -> None:
        """Loop thread: reconnect or re-check the configuration as the change requires."""
        relink = (new.device, new.baud) != (self.cfg.device, self.cfg.baud)
        recheck = relink or cal is not self.cal or new.watchdog_ms != self.cfg.watchdog_ms
        self.cfg, self.cal = new, cal
        if relink:
            self.link.close()
            self.link = SerialLink(new.device, new.baud, on_frame=self._on_frame)
        elif recheck:
            self.config_ok, self.next_handshake = False, 0.0
