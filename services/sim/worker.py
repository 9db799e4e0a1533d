"""The sim's physics process: engine and tick loop on their own core and GIL, no network I/O.

Why a process: mj_step releases the GIL, and any Python thread that takes it meanwhile (a
Zenoh callback, a publishing thread) makes the physics thread wait for it back, every
physics step; and the Zenoh puts cost more right after a tick of physics than in a hot
loop. So this process does no network I/O at all: per tick it writes one message (the
state vector) to the socket and reads the commands that came (services/sim/channel.py);
the service process (services/sim/service.py) decodes, validates, publishes and keeps
the Node (params, health, liveliness, log).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen camera; must precede `import mujoco`

import argparse  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import deque  # noqa: E402

from ragno.services.sim import channel as ch  # noqa: E402
from ragno.services.sim.channel import Channel  # noqa: E402
from ragno.services.sim.parties import ACK  # noqa: E402
from ragno.services.sim.settings import SimSettings, engine_params  # noqa: E402

from ragno.msgs import JointCommand  # noqa: E402

log = logging.getLogger("ragno.sim")
CONFIG_WAIT_S = 60.0  # the service sends the configuration at once; past this it is gone


class PipePort:
    """The loop's Port over the socket to the service (services/sim/loop.py: Port)."""

    def __init__(self, chan: Channel):
        self.chan = chan
        self.stopping = False
        self.gone = False  # the service closed its end
        self.gait_alive = False  # lockstep: the gait's liveliness token, as the service sees it
        self._commands: deque = deque()
        self._acks: list = []
        self.on_params = None  # fn(dict of the live config), set by run()
        self._early_params: dict | None = None  # came before the loop could take them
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
        self.send(ch.TICK + vec.tobytes())

    def image(self, jpeg: bytes, sim_time: float) -> None:
        self.send(ch.IMAGE + ch.IMAGE_TIME.pack(sim_time) + jpeg)

    def stats(self, figures: dict) -> None:
        self.send(ch.FIGURES + json.dumps(figures).encode())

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
        if kind == ch.COMMAND:
            self._commands.append(self._parse(body))
        elif kind == ch.ACK:
            stamp, until, sent = ACK.unpack_from(body)
            self._acks.append((body[ACK.size :].decode(errors="replace"), stamp, until, sent))
        elif kind == ch.PARAMS:
            self.params(json.loads(body))
        elif kind == ch.GAIT:
            self.gait_alive = body[:1] == b"\x01"
        elif kind == ch.STOP:
            self.stopping = True
        else:
            log.warning(
                "physics process: unknown message kind %r from the service (%d bytes): ignored",
                kind,
                len(msg),
            )

    def params(self, new: dict | None) -> None:
        """Live settings to the loop; kept until `on_params` is set (they came with the
        configuration, before the loop was built) and given to it then."""
        if new is not None:
            self._early_params = new
        if self.on_params is not None and self._early_params is not None:
            new, self._early_params = self._early_params, None
            self.on_params(new)

    def commands(self) -> list:
        self._take(0.0)
        out = list(self._commands)
        self._commands.clear()
        return out

    def wait_command(self, timeout: float):
        if not self._commands:
            self._take(timeout)
        return self._commands.popleft() if self._commands else None

    def wait_acks(self, timeout: float) -> list:
        if not self._acks:
            self._take(timeout)
        out, self._acks = self._acks, []
        return out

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
            self.port.send(ch.LOG + bytes((min(record.levelno, 255),)) + text.encode())
        except Exception:  # noqa: BLE001 - logging must never stop the physics
            pass


def _settings(port: PipePort) -> SimSettings | None:
    """The configuration, the service's first message (None: it sent something else);
    what came with it in the same read (the gait's liveliness, a command) is handled."""
    got: list[bytes] = []
    while not got:
        got = port.chan.receive(CONFIG_WAIT_S)
    first, rest = got[0], got[1:]
    if first[:1] != ch.CONFIG:
        log.error("physics process: expected the configuration first, got %r", first[:1])
        return None
    for msg in rest:
        port._handle(msg)
    return SimSettings(**json.loads(first[1:]))


def run(chan: Channel) -> int:
    from ragno.services.sim.loop import SimLoop, load_substeps

    from ragno.twin.engine import SimEngine
    from ragno.twin.model import log_warnings
    from ragno.twin.settings import scenario_of

    port = PipePort(chan)
    root = logging.getLogger()
    root.handlers[:] = [_Forward(port)]
    root.setLevel(logging.INFO)
    cfg = _settings(port)
    if cfg is None:
        return 2
    log_warnings(log)
    loading = load_substeps()
    engine = SimEngine(scenario_of(cfg), engine_params(cfg))
    for note in engine.sm.terrain.notes:
        log.info("terrain: %s", note)
    loop = SimLoop(engine, cfg, port)
    loop.loading = loading
    port.on_params = lambda new: loop.set_params(SimSettings(**new))
    port.params(None)  # any that came before the loop was there
    port.send(ch.READY)
    loop.run()
    port.send(ch.END)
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
    # Stopping is the service's decision (STOP, or its socket closing): a Ctrl-C or a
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
