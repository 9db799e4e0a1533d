"""The socket between the sim service and its physics process: whole messages, each of a kind.

A message is a u32 length and a body that starts with its kind byte:
  service -> physics   CONFIG settings JSON (first), COMMAND JointCommand bytes (validated),
                       PARAMS live settings JSON, ACK a lockstep party's acknowledgement
                       (stamp f64, until f64, the party's name), GAIT whether the
                       gait is alive (u8, lockstep: its liveliness token), STOP
  physics -> service   READY, TICK the state vector (ragno/twin/state.py), FIGURES JSON,
                       IMAGE a camera frame (sim time f64 + JPEG), LOG level u8 + text, END
A closed socket means the other side is gone: the physics process stops, the service
reports the physics process dead.
"""

from __future__ import annotations

import select
import socket
import struct
import threading

CONFIG, COMMAND, PARAMS, ACK, GAIT, STOP = b"G", b"C", b"P", b"A", b"V", b"Q"
READY, TICK, FIGURES, IMAGE, LOG, END = b"H", b"T", b"S", b"I", b"L", b"E"
IMAGE_TIME = struct.Struct("<d")
_LENGTH = struct.Struct("<I")
_READ = 1 << 18  # bytes a recv asks for: a few hundred ticks' state


class Channel:
    """Whole messages over one stream socket (u32 length + body); sends from several
    threads. A stream, not SOCK_SEQPACKET: a Unix datagram queue holds only
    net.unix.max_dgram_qlen (10) messages, so the physics would stall whenever the
    service fell 10 messages behind; a stream's buffer holds a few hundred ticks."""

    def __init__(self, sock: socket.socket):
        self.sock = sock
        sock.setblocking(True)
        self._lock = threading.Lock()
        self._buf = bytearray()

    def send(self, data: bytes) -> None:
        """One message (blocks while the other side's buffer is full: backpressure)."""
        with self._lock:
            self.sock.sendall(_LENGTH.pack(len(data)) + data)

    def receive(self, timeout: float) -> list[bytes]:
        """The whole messages that have arrived, after waiting up to `timeout` s for
        data; EOFError when the other side has closed and nothing is left."""
        # select, not poll: its timeout has microseconds (poll's: milliseconds, and the
        # real-time pacing sleeps here).
        if timeout > 0 and not select.select((self.sock,), (), (), timeout)[0]:
            return []
        closed = self._read_available()
        out = self._split()
        if closed and not out:
            raise EOFError("the other end closed the socket")
        return out

    def _read_available(self) -> bool:
        """Append what the socket holds to the buffer; True if the other end closed."""
        buf, recv, flags = self._buf, self.sock.recv, socket.MSG_DONTWAIT
        while True:
            try:
                data = recv(_READ, flags)
            except BlockingIOError:
                return False
            if not data:
                return True
            buf += data
            if len(data) < _READ:  # all there was: spare the syscall that says so
                return False

    def _split(self) -> list[bytes]:
        """The whole messages at the front of the buffer, taken out of it."""
        buf, head = self._buf, _LENGTH.size
        out, i, size, unpack = [], 0, len(buf), _LENGTH.unpack_from
        while size - i >= head:
            (n,) = unpack(buf, i)
            if size - i - head < n:
                break
            out.append(bytes(buf[i + head : i + head + n]))
            i += head + n
        del buf[:i]
        return out

    def close(self) -> None:
        self.sock.close()
