"""A synchronous serial session with the robot's master, for bring-up tools (doctor, calibrate).

One order at a time: write the frame, read until its reply (matched by SEQ and type) or the
timeout. No thread, no queue: `ragno doctor` and `ragno calibrate` run alone on the link,
before the bridge (services/bridge/link.py is the bridge's own, concurrent link; a service
cannot be imported by the library).
"""

from __future__ import annotations

import errno
import os
import time

import serial

from ragno.link import protocol as sp

READ_CHUNK_S = 0.02  # one read blocks at most this long, then the deadline is looked at
WRITE_TIMEOUT_S = 1.0  # a write stuck this long (a wedged device) is an error


class SessionError(Exception):
    """The device cannot be opened or used; the message names it and what happened."""


class DeviceMissing(SessionError):
    """The device does not exist (not plugged in, Bluetooth not bound, pty gone)."""


class Session:
    """The serial device at `url` (a path or any pyserial URL), spoken to frame by frame."""

    def __init__(self, url: str, baud: int = sp.BAUD, timeout_s: float = 0.5):
        self.url, self.baud, self.timeout_s = url, baud, timeout_s
        self.port: serial.SerialBase | None = None
        self.parser = sp.FrameParser()
        self._seq = 0
        self.rtts: list[float] = []
        self.timeouts = 0

    def open(self) -> Session:
        """Open the device; DeviceMissing or SessionError name it."""
        if "://" not in self.url and not os.path.exists(self.url):
            raise DeviceMissing(f"serial device {self.url} not found")
        try:
            self.port = serial.serial_for_url(
                self.url, baudrate=self.baud, timeout=READ_CHUNK_S, write_timeout=WRITE_TIMEOUT_S
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            if getattr(exc, "errno", None) == errno.ENOENT:
                raise DeviceMissing(f"serial device {self.url} not found") from None
            raise SessionError(f"cannot open serial device {self.url}: {exc}") from None
        self.port.reset_input_buffer()
        return self

    def close(self) -> None:
        port, self.port = self.port, None
        if port is not None:
            port.close()

    def __enter__(self) -> Session:
        return self.open() if self.port is None else self

    def __exit__(self, *exc) -> None:
        self.close()

    def next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def send(self, frame: sp.Frame) -> None:
        """Write one frame (built, so validated, by the caller: nothing malformed leaves)."""
        if self.port is None:
            raise SessionError(f"serial device {self.url} is not open")
        try:
            self.port.write(sp.encode(frame))
        except (serial.SerialException, OSError) as exc:
            raise SessionError(f"serial device {self.url}: write failed ({exc})") from None

    def request(self, make, timeout_s: float | None = None) -> sp.Frame | None:
        """Send `make(seq)` and return its reply (an expected type with its SEQ), None when
        none came within the timeout. Frames for other orders are dropped."""
        frame = make(self.next_seq())
        t0 = time.monotonic()
        self.send(frame)
        deadline = t0 + (self.timeout_s if timeout_s is None else timeout_s)
        while time.monotonic() < deadline:
            try:
                data = self.port.read(max(1, self.port.in_waiting))
            except (serial.SerialException, OSError) as exc:
                raise SessionError(f"serial device {self.url}: read failed ({exc})") from None
            for reply in self.parser.feed(data):
                if reply.seq == frame.seq and isinstance(reply, frame.REPLIES):
                    self.rtts.append(time.monotonic() - t0)
                    return reply
        self.timeouts += 1
        return None

    def measurement(self) -> sp.Frame | None:
        """One STATE_REQUEST -> MEASUREMENT (None: no answer)."""
        m = self.request(lambda s: sp.StateRequest(seq=s))
        return m if isinstance(m, sp.Measurement) else None

    def set_refs(self, pulses_us, modes=None) -> None:
        """SET_REFS (silent on success; a NAK would only come back for a bad frame, which
        the frame's own checks have refused already)."""
        modes = modes or [sp.ReflexMode.STANCE] * sp.NUM_LEGS
        pulses = [int(round(v)) for v in pulses_us]
        self.send(sp.SetRefs(pulses_us=pulses, modes=modes, seq=self.next_seq()))
