"""The sim's physics process: engine and tick loop on their own core and GIL, talking to the service over a socket pair.

Why a process: mj_step releases the GIL, and any Python thread that takes it meanwhile (a
Zenoh callback, a publishing thread) makes the physics thread wait for it back, every
2 ms step; the Zenoh puts themselves cost more cold, after a tick of physics, than hot
(measured: docs in services/sim/README.md). Here the physics process does no network
I/O at all: per tick it writes one message (the five payloads) to the socket and reads
the commands that came; the service process (services/sim/main.py) decodes, validates,
publishes and keeps the Node (params, health, liveliness, log).

Messages go over a stream socket pair (`Channel`: u32 length + body, one syscall a
message), each starting with a kind byte:
  service -> physics   G config JSON (first), C JointCommand bytes (validated),
                       P live config JSON, Q stop
  physics -> service   H ready, T tick (the state vector, ragno/twin/state.py),
                       S figures JSON, I camera frame (sim time f64 + JPEG),
                       L log record (level u8 + text), E end
A closed socket means the other side is gone: the physics process stops, the service
reports the physics process dead.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen camera; must precede `import mujoco`

import argparse  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import select  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import struct  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from collections import deque  # noqa: E402

IMAGE_TIME = struct.Struct("<d")
_LENGTH = struct.Struct("<I")
_READ = 1 << 18
log = logging.getLogger("ragno.sim")


class Channel:
    """Whole messages over one stream socket (u32 length + body); sends from several
    threads. A stream, not SOCK_SEQPACKET: a Unix datagram queue holds only
    net.unix.max_dgram_qlen (10) messages, so the physics would stall whenever the
    service fell 10 messages behind; a stream buffers ~200 kB (a few hundred ticks)."""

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
        buf, recv, flags = self._buf, self.sock.recv, socket.MSG_DONTWAIT
        closed = False
        while True:
            try:
                data = recv(_READ, flags)
            except BlockingIOError:
                break
            if not data:
                closed = True
                break
            buf += data
            if len(data) < _READ:  # all there was: spare the syscall that says so
                break
        out, i, size, unpack = [], 0, len(buf), _LENGTH.unpack_from
        while size - i >= 4:
            (n,) = unpack(buf, i)
            if size - i - 4 < n:
                break
            out.append(bytes(buf[i + 4 : i + 4 + n]))
            i += 4 + n
        del buf[:i]
        if closed and not out:
            raise EOFError("the other end closed the socket")
        return out

    def close(self) -> None:
        self.sock.close()


class PipePort:
    """The loop's Port over the socket to the service (services/sim/loop.py: Port)."""

    def __init__(self, chan: Channel):
        self.chan = chan
        self.stopping = False
        self.gone = False  # the service closed its end
        self._commands: deque = deque()
        self.on_params = None  # fn(dict of the live config), set by run()
        from ragno.msgs import JointCommand

        self._parse = JointCommand.FromString

    # -- to the service
    def send(self, data: bytes) -> None:
        if self.gone:
            return
        try:
            self.chan.send(data)
        except OSError:
            self.gone = self.stopping = True

    def publish(self, vec) -> None:
        self.send(b"T" + vec.tobytes())

    def image(self, jpeg: bytes, sim_time: float) -> None:
        self.send(b"I" + IMAGE_TIME.pack(sim_time) + jpeg)

    def stats(self, figures: dict) -> None:
        self.send(b"S" + json.dumps(figures).encode())

    # -- from the service
    def _take(self, timeout: float) -> None:
        """Handle what arrives within `timeout` s (0: what is there)."""
        if self.gone:
            return
        try:
            for msg in self.chan.receive(timeout):
                self._handle(msg)
        except (EOFError, OSError):
            self.gone = self.stopping = True

    def _handle(self, msg: bytes) -> None:
        kind, body = msg[:1], msg[1:]
        if kind == b"C":
            self._commands.append(self._parse(body))
        elif kind == b"P" and self.on_params is not None:
            self.on_params(json.loads(body))
        elif kind == b"Q":
            self.stopping = True
        elif kind != b"P":
            log.warning(
                "physics process: unknown message kind %r from the service (%d bytes): ignored",
                kind,
                len(msg),
            )

    def commands(self) -> list:
        self._take(0.0)
        out = list(self._commands)
        self._commands.clear()
        return out

    def wait_command(self, timeout: float):
        if not self._commands:
            self._take(timeout)
        return self._commands.popleft() if self._commands else None

    def sleep(self, seconds: float) -> None:
        """Until `seconds` from now (pacing), handling what arrives meanwhile."""
        end = time.monotonic() + seconds
        while not self.stopping:
            left = end - time.monotonic()
            if left <= 0:
                return
            self._take(left)


class _Forward(logging.Handler):
    """The physics process's log records go to the service, which logs (and mirrors) them."""

    def __init__(self, port: PipePort):
        super().__init__()
        self.port = port

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = record.getMessage()
            if record.exc_info:
                text += "\n" + logging.Formatter().formatException(record.exc_info)
            self.port.send(b"L" + bytes((min(record.levelno, 255),)) + text.encode())
        except Exception:  # noqa: BLE001 - logging must never stop the physics
            pass


def run(chan: Channel) -> int:
    from ragno.services.sim.loop import SimLoop
    from ragno.services.sim.main import SimSettings, engine_params, scenario_of

    from ragno.twin.engine import SimEngine

    port = PipePort(chan)
    root = logging.getLogger()
    root.handlers[:] = [_Forward(port)]
    root.setLevel(logging.INFO)
    first = b""
    while not first:
        got = chan.receive(60.0)
        first = got[0] if got else b""
    if first[:1] != b"G":
        log.error("physics process: expected the configuration first, got %r", first[:1])
        return 2
    cfg = SimSettings(**json.loads(first[1:]))
    import mujoco

    mujoco.set_mju_user_warning(lambda text: log.warning("mujoco: %s", text.strip()))
    engine = SimEngine(scenario_of(cfg), engine_params(cfg))
    for note in engine.sm.terrain.notes:
        log.info("terrain: %s", note)
    loop = SimLoop(engine, cfg, port)
    port.on_params = lambda new: loop.set_params(SimSettings(**new))
    port.send(b"H")
    loop.run()
    port.send(b"E")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m ragno.services.sim.worker", description=__doc__.splitlines()[0]
    )
    ap.add_argument(
        "--fd",
        type=int,
        required=True,
        help="the socket to the sim service (started by `ragno sim`, not by hand)",
    )
    args = ap.parse_args(argv)
    # Stopping is the service's decision (Q, or its socket closing): a Ctrl-C or a
    # SIGTERM to the process group reaches the service, which stops this process cleanly.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        chan = Channel(socket.socket(fileno=args.fd))
    except OSError as exc:
        print(
            f"{ap.prog}: --fd {args.fd} is not a socket ({exc.strerror}); this process is "
            "started by `ragno sim`",
            file=sys.stderr,
        )
        return 2
    try:
        return run(chan)
    except (EOFError, OSError):
        return 0  # the service went away first
    finally:
        chan.close()


if __name__ == "__main__":
    sys.exit(main())
