"""Test fixture: a virtual Ragno master on a pty, answering the serial protocol (before simavr).

NOT robot code. It speaks through `ragno.link.protocol` on the master side of a pty
and publishes the slave side as a symlink (the path the bridge opens), so tests can
make the device vanish (`disappear()`: the pty is closed and the symlink removed) and
come back (`reappear()`: a new pty behind the same symlink), like /dev/rfcomm0 when the
radio drops. Its model, deliberately simple:

* servos: first-order motion (time constant `tau_s`) of the raw pulse width towards
  clamp(reference + offset, min_us, max_us) of the stored configuration;
* pots: 10-bit, linear over the raw 900..2100 us travel (what the bridge's default
  calibration and the sim assume); accelerometer 200 counts/g and gyro 146.7 counts
  per rad/s around mid-scale, from the `roll`, `pitch`, `yaw_rate` knobs;
* foot switches (`set_foot`): a switch closing while its leg is in SWING blocks the leg
  (its references freeze) until a SET_REFS with RELEASE for it;
* watchdog (the firmware's rule): only orders to the servos (SET_REFS, HOLD, RELAX) arm
  and re-arm it, requests and CONFIG do not; none for watchdog_ms -> hold position and
  report WATCHDOG (and WATCHDOG_TRIPPED once) until the next servo order;
* knobs: `silent` (read and drop everything), `watchdog_enabled`, `reply_delay_s`
  (every reply leaves that much later: a slow link), `max_requests_outstanding`
  (observed: the most STATE_REQUESTs received and not yet answered at once),
  `inject(bytes)` (garbage towards the host), `config_override` (fields the CONFIG_DATA
  answer reports differently, as a robot with another configuration would), `received`
  (the orders it got).

Pacing (`pace_baud`): a pty moves bytes instantly, so for honest throughput figures the
robot delivers each frame only when its last byte would have crossed a UART at that
baud (10 bit times per byte, 8N1): uplink frames are handled, and replies written, at
their wire time. duplex="half" puts both directions on one timeline (the bound that
EXCHANGE_BYTES / MAX_EXCHANGE_RATE_HZ describe); "full" gives each direction its own.

Also a script (the link bench runs it in its own process so it shares no GIL):
    python tests/virtual_robot.py --link /tmp/robot.tty [--pace-baud 115200 --duplex half]
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import sys
import threading
import time
import tty
from collections import deque
from pathlib import Path

import numpy as np

from ragno.link import protocol as sp

G = 9.81
US_MIN, US_MAX = 900.0, 2100.0
POT_PER_US = sp.ADC_MAX / (US_MAX - US_MIN)
ACCEL_COUNTS_PER_G = 200.0
GYRO_COUNTS_PER_RAD_S = 12.5e-3 / (5.0 / 1024) * 180.0 / math.pi
MID = sp.ADC_MAX / 2.0


class VirtualRobot:
    """The master + legs + servos behind one pty. start() / stop(); knobs are attributes."""

    def __init__(
        self,
        link: str | Path,
        *,
        tau_s: float = 0.03,
        pace_baud: float | None = None,
        duplex: str = "half",
    ):
        self.link = Path(link)
        self.tau_s = tau_s
        self.byte_time = 10.0 / pace_baud if pace_baud else 0.0
        self.duplex = duplex
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self._master = self._slave = -1
        self._wake_r, self._wake_w = os.pipe()
        # knobs
        self.silent = False
        self.watchdog_enabled = True
        self.reply_delay_s = 0.0
        self.config_override: dict | None = None
        self.roll = self.pitch = self.yaw_rate = 0.0
        self.gyro_bias_counts = 0.0
        self.leg_faults = [False] * 6
        # observed
        self.received: deque[tuple[float, sp.Frame]] = deque(maxlen=20000)
        self.dropped_bytes = 0
        self.answered = 0
        self.requests_outstanding = 0
        self.max_requests_outstanding = 0
        self.opens = 0
        self._reset_state()

    def _reset_state(self) -> None:
        self.config = sp.default_config()
        self.config_source = sp.ConfigSource.DEFAULTS
        self.pos_us = np.full(18, 1500.0)
        self.target_us = np.full(18, 1500.0)
        self.modes = [sp.ReflexMode.STANCE] * 6
        self.blocked = [False] * 6
        self.feet = [False] * 6
        self.hold = self.relaxed = self.watchdog = False
        self.watchdog_armed = False
        self.no_refs = True
        self.errors = sp.Errors(0)
        self.refs_seq = 0
        self._last_order = time.monotonic()
        self._parser = sp.FrameParser()
        self._inq: deque[tuple[float, list]] = deque()
        self._outq: deque[tuple[float, bytes, bool]] = deque()
        self._txbuf = bytearray()
        self._up_free = self._down_free = 0.0

    # -- life cycle ------------------------------------------------------------------
    def start(self) -> VirtualRobot:
        self._open_pty()
        self._running.set()
        self._thread = threading.Thread(target=self._run, daemon=True, name="virtual-robot")
        self._thread.start()
        return self

    def stop(self) -> None:
        self._running.clear()
        os.write(self._wake_w, b"x")
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._close_pty()
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: bytes as they are
        tty.setraw(master)
        os.set_blocking(master, False)
        name = os.ttyname(slave)
        tmp = self.link.with_name(self.link.name + ".new")
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        tmp.symlink_to(name)
        with self._lock:
            self._master, self._slave = master, slave
            self._parser.reset()
            self._txbuf.clear()
            self._inq.clear()
            self._outq.clear()
            self.requests_outstanding = 0
        os.replace(tmp, self.link)
        self.opens += 1

    def _close_pty(self) -> None:
        with self._lock:
            fds, self._master, self._slave = (self._master, self._slave), -1, -1
        if self.link.is_symlink():
            self.link.unlink()
        for fd in fds:
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass

    def disappear(self) -> None:
        """The device goes away: the pty closes under the host, the path vanishes."""
        self._close_pty()
        os.write(self._wake_w, b"x")

    def reappear(self) -> None:
        """The device comes back (a fresh pty behind the same path; state kept, as a
        robot whose radio dropped but whose master kept running)."""
        self._open_pty()
        os.write(self._wake_w, b"x")

    def inject(self, data: bytes) -> None:
        """Bytes towards the host, ahead of whatever is queued (line noise)."""
        with self._lock:
            self._txbuf += data
        os.write(self._wake_w, b"x")

    def set_foot(self, leg: int, closed: bool) -> None:
        with self._lock:
            if closed and not self.feet[leg] and self.modes[leg] == sp.ReflexMode.SWING:
                self.blocked[leg] = True
                self.target_us[3 * leg : 3 * leg + 3] = self.pos_us[3 * leg : 3 * leg + 3]
            self.feet[leg] = closed

    def orders(self, cls: type | None = None) -> list[sp.Frame]:
        with self._lock:
            return [f for _, f in self.received if cls is None or isinstance(f, cls)]

    # -- the loop --------------------------------------------------------------------
    def _run(self) -> None:
        last = time.monotonic()
        while self._running.is_set():
            now = time.monotonic()
            with self._lock:
                self._physics(now - last)
                last = now
                while self._inq and self._inq[0][0] <= now:
                    for f in self._inq.popleft()[1]:
                        self._handle(f, now)
                while self._outq and self._outq[0][0] <= now:
                    _, data, meas = self._outq.popleft()
                    self._txbuf += data
                    self.requests_outstanding -= meas
                self._flush()
                master = self._master
                due = [q[0][0] for q in (self._inq, self._outq) if q]
                want_write = bool(self._txbuf) and master >= 0
            timeout = 0.005 if not due else max(0.0, min(min(due) - time.monotonic(), 0.005))
            rl = [self._wake_r] + ([master] if master >= 0 else [])
            try:
                r, _, _ = select.select(rl, [master] if want_write else [], [], timeout)
            except (OSError, ValueError):
                continue  # the pty was closed under us by disappear()
            if self._wake_r in r:
                os.read(self._wake_r, 64)
            if master >= 0 and master in r:
                self._receive(master)

    def _receive(self, master: int) -> None:
        try:
            data = os.read(master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return  # no slave open right now (EIO): nobody is there
        t = time.monotonic()
        with self._lock:
            if self.silent:
                self.dropped_bytes += len(data)
                return
            frames = self._parser.feed(data)
            if not self.byte_time:
                for f in frames:
                    self._handle(f, t)
                return
            start = max(t, self._up_free)
            end = start + len(data) * self.byte_time
            self._up_free = end
            if self.duplex == "half":
                self._down_free = end
            self._inq.append((end, frames))

    def _flush(self) -> None:
        if not self._txbuf or self._master < 0:
            return
        try:
            n = os.write(self._master, self._txbuf)
            del self._txbuf[:n]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self._txbuf.clear()
        if len(self._txbuf) > 65536:  # nobody reads: a real UART would overrun too
            self._txbuf.clear()
            self.errors |= sp.Errors.TX_OVERFLOW

    def _reply(self, frame: sp.Frame, now: float) -> None:
        data = sp.encode(frame)
        self.answered += 1
        meas = isinstance(frame, sp.Measurement)
        if not self.byte_time and not self.reply_delay_s:
            self._txbuf += data
            self.requests_outstanding -= meas
            return
        start = max(now + self.reply_delay_s, self._down_free)
        end = start + len(data) * self.byte_time
        self._down_free = end
        if self.duplex == "half":
            self._up_free = end
        self._outq.append((end, data, meas))

    def _physics(self, dt: float) -> None:
        cfg = self.config
        if (
            self.watchdog_enabled
            and self.watchdog_armed
            and not self.watchdog
            and time.monotonic() - self._last_order > cfg.watchdog_ms / 1000.0
        ):
            self.watchdog = True
            self.errors |= sp.Errors.WATCHDOG_TRIPPED
            self.target_us[:] = self.pos_us
        if self.relaxed or self.no_refs or dt <= 0:
            return
        self.pos_us += (self.target_us - self.pos_us) * (1.0 - math.exp(-dt / self.tau_s))

    # -- orders ----------------------------------------------------------------------
    def _handle(self, f: sp.Frame, now: float) -> None:
        self.received.append((now, f))
        if isinstance(f, sp.StateRequest):  # a request: does not re-arm the watchdog
            self.requests_outstanding += 1
            self.max_requests_outstanding = max(
                self.max_requests_outstanding, self.requests_outstanding
            )
            self._reply(self._measurement(f.seq), now)
        elif isinstance(f, sp.SetRefs):
            self._set_refs(f)
            self._servo_order()
        elif isinstance(f, (sp.Hold, sp.Relax)):
            self.hold, self.relaxed = isinstance(f, sp.Hold), isinstance(f, sp.Relax)
            self._servo_order()
            self._reply(sp.Ack(order=f.TYPE_ID, seq=f.seq), now)
        elif isinstance(f, sp.Config):
            self.config = sp.Config(
                **{k: getattr(f, k) for k in ("offsets_us", "min_us", "max_us", "watchdog_ms")}
            )
            self.config_source = sp.ConfigSource.HOST
            self._reply(sp.Ack(order=f.TYPE_ID, seq=f.seq), now)
        elif isinstance(f, sp.ConfigRead):
            values = {
                k: getattr(self.config, k)
                for k in ("offsets_us", "min_us", "max_us", "watchdog_ms")
            }
            values.update(self.config_override or {})
            crc = sp.config_crc(sp.Config(**values))
            self._reply(
                sp.ConfigData(**values, config_crc=crc, source=self.config_source, seq=f.seq), now
            )
        elif isinstance(f, sp.Version):
            self._reply(
                sp.VersionInfo(
                    protocol=sp.PROTOCOL_VERSION,
                    fw_major=0,
                    fw_minor=1,
                    fw_patch=0,
                    schema_crc=sp.SCHEMA_CRC,
                    seq=f.seq,
                ),
                now,
            )
        elif isinstance(f, sp.Ping):
            self._reply(sp.Pong(token=f.token, seq=f.seq), now)
        else:
            self._reply(sp.Nak(order=f.TYPE_ID, code=sp.NakCode.NOT_AN_ORDER, seq=f.seq), now)

    def _servo_order(self) -> None:
        self.watchdog, self.watchdog_armed = False, True
        self._last_order = time.monotonic()

    def _set_refs(self, f: sp.Frame) -> None:
        cfg = self.config
        raw = np.asarray(f.pulses_us, float) + np.asarray(cfg.offsets_us, float)
        clamped = np.clip(raw, cfg.min_us, cfg.max_us)
        if np.any(clamped != raw):
            self.errors |= sp.Errors.CLAMPED
        for leg, mode in enumerate(f.modes):
            sl = slice(3 * leg, 3 * leg + 3)
            if mode == sp.ReflexMode.RELEASE:
                self.blocked[leg] = False
            if not self.blocked[leg]:
                self.target_us[sl] = clamped[sl]
        if self.no_refs:
            self.pos_us[:] = self.target_us  # servos jump to their first pulse at power-up
        self.modes = list(f.modes)
        self.refs_seq = f.seq
        self.no_refs = self.hold = self.relaxed = False

    def _measurement(self, seq: int) -> sp.Frame:
        pots = np.clip(np.rint((self.pos_us - US_MIN) * POT_PER_US), 0, sp.ADC_MAX)
        ax = -G * math.sin(self.pitch)
        ay = G * math.sin(self.roll) * math.cos(self.pitch)
        adc = lambda v: int(min(sp.ADC_MAX, max(0, round(v))))  # noqa: E731
        status = sp.Status(0)
        for on, bit in (
            (self.watchdog, sp.Status.WATCHDOG),
            (self.hold, sp.Status.HOLD),
            (self.relaxed, sp.Status.RELAXED),
            (self.no_refs, sp.Status.NO_REFS),
            (self.config_source == sp.ConfigSource.DEFAULTS, sp.Status.CONFIG_DEFAULT),
        ):
            if on:
                status |= bit
        errors, self.errors = self.errors, sp.Errors(0)
        return sp.Measurement(
            pots=[int(p) for p in pots],
            foot_switches=list(self.feet),
            accel_x=adc(MID + ax / G * ACCEL_COUNTS_PER_G),
            accel_y=adc(MID + ay / G * ACCEL_COUNTS_PER_G),
            gyro=adc(MID + self.yaw_rate * GYRO_COUNTS_PER_RAD_S + self.gyro_bias_counts),
            blocked=list(self.blocked),
            leg_faults=list(self.leg_faults),
            status=status,
            errors=errors,
            refs_seq=self.refs_seq,
            seq=seq,
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--link", required=True, help="symlink path to create for the pty")
    ap.add_argument("--pace-baud", type=float, default=None, help="pace to this baud (8N1)")
    ap.add_argument("--duplex", choices=("half", "full"), default="half")
    ap.add_argument("--tau-s", type=float, default=0.03)
    args = ap.parse_args(argv)
    robot = VirtualRobot(
        args.link, tau_s=args.tau_s, pace_baud=args.pace_baud, duplex=args.duplex
    ).start()
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    print(f"ready {robot.link}", flush=True)
    done.wait()
    robot.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
