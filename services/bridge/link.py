"""The serial link to the robot's master: open any pyserial URL, frame I/O, request/response, stats.

`SerialLink` owns one port and a reader thread. Orders go out with `send()` (one write,
several frames allowed, so SET_REFS + STATE_REQUEST leave together); each order gets the
next sequence number, and the frames the spec says the master may answer with are
awaited under that number. Replies are matched by SEQ and type; everything the parser
finds is also handed to `on_frame(frame, rtt_s)` (rtt_s is None for a frame no order
was waiting for). A read or write error marks the link `lost`; the owner closes it and
opens it again (`open()`), with its own backoff. Nothing here blocks for long: a request
waits at most its timeout.
"""

from __future__ import annotations

import errno
import logging
import os
import threading
import time
from collections import deque
from collections.abc import Callable

import serial

from ragno.link import protocol as sp

READ_WAIT_S = 0.05  # the reader blocks this long for data, then checks whether to stop
WRITE_TIMEOUT_S = 1.0  # a write stuck this long (a wedged device) fails and marks the link lost
READER_EXIT_S = 1.0  # close() waits this long for the reader, which wakes within READ_WAIT_S


class LinkError(Exception):
    """The link cannot be used (open failed, lost); the message names the device."""


class DeviceMissing(LinkError):
    """The device does not exist (not plugged in, Bluetooth not bound, pty gone)."""


class _Pending:
    __slots__ = ("order", "expect", "sent_at", "event", "reply")

    def __init__(self, order: type, expect: tuple[type, ...], sent_at: float, wait: bool):
        self.order, self.expect, self.sent_at = order, expect, sent_at
        self.event = threading.Event() if wait else None
        self.reply: sp.Frame | None = None


class RateMeter:
    """Events per second over a sliding window."""

    def __init__(self, window_s: float = 2.0):
        self.window = window_s
        self._t: deque[float] = deque()
        self._lock = threading.Lock()
        self._since = time.monotonic()

    def tick(self, n: int = 1, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        with self._lock:
            self._t.extend([now] * n)
            self._trim(now)

    def _trim(self, now: float) -> None:
        while self._t and self._t[0] < now - self.window:
            self._t.popleft()

    def rate(self) -> float:
        now = time.monotonic()
        with self._lock:
            self._trim(now)
            # Over the time since the meter started when that is shorter than the window,
            # so that the first seconds do not read low.
            return len(self._t) / max(1e-3, min(self.window, now - self._since))


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


class SerialLink:
    """One serial port (any pyserial URL) speaking the Ragno frame protocol."""

    def __init__(
        self,
        url: str,
        baud: int = sp.BAUD,
        on_frame: Callable[[sp.Frame, float | None], None] | None = None,
        rtt_window: int = 1000,
    ):
        self.url, self.baud, self.on_frame = url, baud, on_frame
        self.port: serial.SerialBase | None = None
        self.parser = sp.FrameParser()
        self._seq = 0
        self._pending: dict[int, _Pending] = {}
        self._lock = threading.Lock()  # pending table and seq
        self._wlock = threading.Lock()  # one writer at a time
        self._reader: threading.Thread | None = None
        self._stop = threading.Event()
        self.lost_reason: str | None = None
        self.rtts: deque[float] = deque(maxlen=rtt_window)
        self.rx_rate = RateMeter()
        self.timeouts = 0
        self.opens = 0

    # -- life cycle ----------------------------------------------------------------
    def open(self) -> None:
        """Open the port and start reading; DeviceMissing / LinkError name the device."""
        self.close()
        try:
            port = serial.serial_for_url(
                self.url, baudrate=self.baud, timeout=READ_WAIT_S, write_timeout=WRITE_TIMEOUT_S
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise self._open_error(exc) from None
        self.port = port
        self.parser.reset()
        self.lost_reason = None
        with self._lock:
            self._pending.clear()
        self._stop.clear()
        self.opens += 1
        self._reader = threading.Thread(
            target=self._read_loop, daemon=True, name="bridge-serial-reader"
        )
        self._reader.start()

    def _open_error(self, exc: Exception) -> LinkError:
        code = getattr(exc, "errno", None)
        text = str(exc)
        if (
            code == errno.ENOENT
            or "No such file" in text
            or ("://" not in self.url and not os.path.exists(self.url))
        ):
            return DeviceMissing(f"serial device {self.url} not found")
        return LinkError(f"cannot open serial device {self.url}: {text}")

    def close(self) -> None:
        self._stop.set()
        # The reader wakes within its read timeout; let it go before the fd disappears.
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(timeout=READER_EXIT_S)
        self._reader = None
        port, self.port = self.port, None
        if port is not None:
            try:
                port.close()
            except Exception:  # noqa: BLE001 - a vanished device may fail to close
                pass
        with self._lock:
            for p in self._pending.values():
                if p.event is not None:
                    p.event.set()
            self._pending.clear()

    @property
    def is_open(self) -> bool:
        return self.port is not None

    @property
    def lost(self) -> bool:
        return self.lost_reason is not None

    def _mark_lost(self, reason: str) -> None:
        if self.lost_reason is None:
            self.lost_reason = reason
        self._stop.set()
        with self._lock:
            for p in self._pending.values():
                if p.event is not None:
                    p.event.set()

    # -- sending -------------------------------------------------------------------
    def next_seq(self) -> int:
        with self._lock:
            self._seq = (self._seq + 1) & 0xFF
            return self._seq

    def send(self, *frames: sp.Frame, expect: bool = True, wait: bool = False) -> list[int]:
        """Write frames in one write; register the replies they expect. Returns their seqs.

        Frames are built (and so validated) by the caller: a bad value raised
        ProtocolError before anything reached this point, so no malformed byte is sent.
        """
        port = self.port
        if port is None or self.lost:
            raise LinkError(
                f"serial device {self.url} is not open"
                + (f" ({self.lost_reason})" if self.lost_reason else "")
            )
        data = b"".join(sp.encode(f) for f in frames)
        now = time.monotonic()
        with self._lock:
            for f in frames:
                # SET_REFS is silent on success (only a NAK may come back): nothing to await.
                if expect and any(r is not sp.Nak for r in f.REPLIES):
                    self._pending[f.seq] = _Pending(type(f), f.REPLIES, now, wait)
        try:
            with self._wlock:
                port.write(data)
        except (serial.SerialException, OSError) as exc:
            self._mark_lost(f"write failed: {exc}")
            raise LinkError(f"serial device {self.url}: write failed ({exc})") from None
        return [f.seq for f in frames]

    def request(self, frame: sp.Frame, timeout: float) -> sp.Frame | None:
        """Send one order and wait for its reply (None on timeout, counted)."""
        (seq,) = self.send(frame, wait=True)
        with self._lock:
            pend = self._pending.get(seq)
        if pend is None or pend.event is None:
            return None
        pend.event.wait(timeout)
        with self._lock:
            if self._pending.get(seq) is pend:
                del self._pending[seq]
        if pend.reply is None:
            if not self.lost:
                self.timeouts += 1
            return None
        return pend.reply

    def expire(self, timeout: float) -> int:
        """Forget replies older than `timeout` s that nobody waits for; count them."""
        now = time.monotonic()
        with self._lock:
            old = [
                s for s, p in self._pending.items() if p.event is None and now - p.sent_at > timeout
            ]
            for s in old:
                del self._pending[s]
        self.timeouts += len(old)
        return len(old)

    def in_flight(self, order: type | None = None) -> int:
        """Orders awaiting their reply (of that frame type only, if given)."""
        with self._lock:
            if order is None:
                return len(self._pending)
            return sum(1 for p in self._pending.values() if p.order is order)

    # -- receiving -----------------------------------------------------------------
    def _read_loop(self) -> None:
        port = self.port
        while port is not None and not self._stop.is_set():
            try:
                data = port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                # TypeError/AttributeError: pyserial's fd vanished under a concurrent close.
                if not self._stop.is_set():
                    self._mark_lost(f"read failed: {exc}")
                return
            if not data:
                continue
            now = time.monotonic()
            frames = self.parser.feed(data)
            if frames:
                self.rx_rate.tick(len(frames), now)
            for f in frames:
                self._dispatch(f, now)

    def _dispatch(self, frame: sp.Frame, now: float) -> None:
        rtt = None
        with self._lock:
            pend = self._pending.get(frame.seq)
            if pend is not None and isinstance(frame, pend.expect):
                rtt = now - pend.sent_at
                pend.reply = frame
                if pend.event is not None:
                    pend.event.set()
                else:
                    del self._pending[frame.seq]
        if rtt is not None:
            self.rtts.append(rtt)
        if self.on_frame is not None:
            try:
                self.on_frame(frame, rtt)
            except Exception:  # noqa: BLE001 - a consumer bug must not stop the reader
                logging.getLogger("ragno.bridge").exception("frame handler failed")

    # -- statistics ----------------------------------------------------------------
    def rtt_ms(self, q: float) -> float:
        return 1000.0 * _percentile(list(self.rtts), q)
