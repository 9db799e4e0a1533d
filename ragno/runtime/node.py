"""The node runtime of every service: Zenoh session, typed pub/sub, liveliness, params, health.

A service's main is small:

    def main(cfg: GaitSettings, opts: NodeOptions) -> int:
        with Node("gait", opts, params=cfg) as node:
            pub = node.publisher(keys.CMD_JOINTS)
            state = node.latest(keys.STATE_JOINTS)          # last valid message, or None
            node.subscribe(keys.CMD_VELOCITY, on_velocity)  # callback gets a validated message
            for _ in node.ticks(cfg.rate_hz):               # ends on SIGINT/SIGTERM
                pub.put(make_command(state.get()))
        return 0

`node.ticks()`, `node.spin()` and the first publish (`node.ready()`) declare the liveliness
token once the service's inputs and outputs exist, so "alive" means "ready for messages".

Malformed messages never reach a callback: they are counted per key, logged (rate
limited) and shown in the health message. `Node` declares the liveliness token
`ragno/<robot>/alive/<service>`, the parameter queryable `ragno/<robot>/params/<service>`
(get: JSON of the parameters; get with a JSON payload: validated set), publishes
`health/<service>` once a second and mirrors its log records on `log/<service>`
(foxglove.Log). The session is always closed on exit (docs/design.md §10).

Its parts in their own modules: where and how it connects (options.py: NodeOptions, the
session), the log format and mirror (logs.py), the health message (health.py) and the
parameter queryable (params.py).
"""

from __future__ import annotations

import dataclasses
import logging
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import zenoh

from ragno.config import ConfigError, Settings
from ragno.msgs import Health, keys
from ragno.msgs.keyspec import KeySpec, QoS
from ragno.runtime import codec
from ragno.runtime.endpoints import Inbox, Latest, Publisher, Ring, _qos_kwargs
from ragno.runtime.health import HealthReport
from ragno.runtime.logs import ZenohLogHandler, setup_logging
from ragno.runtime.options import (
    MODES,
    NodeOptions,
    add_node_args,
    node_options_from_args,
    open_session,
)
from ragno.runtime.params import ParamsQueryable
from ragno.runtime.rejects import RejectRate

# The options, the session and the logging live in their own modules; the names stay
# importable from here too.
__all__ = [
    "Inbox",
    "Latest",
    "MODES",
    "Node",
    "NodeOptions",
    "Publisher",
    "add_node_args",
    "node_options_from_args",
    "open_session",
    "run_main",
    "setup_logging",
]


# How long (s) a starting node waits for a node of the same service and robot to answer
ALREADY_ALIVE_WAIT_S = 0.5
ALREADY_ASK_S = 0.1  # one question of a peer's, repeated until then


class Node(HealthReport, ParamsQueryable):
    """One service's presence on the stack. Use as a context manager."""

    def __init__(
        self,
        service: str,
        options: NodeOptions | None = None,
        params: Settings | None = None,
        on_params: Callable[[Settings], None] | None = None,
        install_signals: bool = True,
    ):
        self.service = service
        self.options = options or NodeOptions.from_env()
        self.robot = self.options.robot
        self.params = params
        self._on_params = on_params
        self.stop_event = threading.Event()
        self.log = logging.getLogger(f"ragno.{service}")
        self.rejected: dict[str, int] = {}
        self._last_reject_log: dict[str, float] = {}
        self._reject_rate = RejectRate()
        self._degraded_by_rejects = False
        self._stats: dict[str, Callable[[], float]] = {}
        self._state, self._detail = Health.STATE_STARTING, ""
        self._entities: list[Any] = []
        self._clock: Callable[[], float] = time.time
        self._started = time.monotonic()
        self._log_pub: Publisher | None = None
        self._install_signals = install_signals
        self.session: zenoh.Session | None = None
        self._token = None
        self._twin: str | None = None  # the key of this service's twin, if one answered

    # -- life cycle -------------------------------------------------------------------
    def open(self) -> Node:
        setup_logging()
        if self._install_signals and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, self._on_signal)
        if self.options.secure_dir and not self.options.role:
            self.options = dataclasses.replace(self.options, role=self.service)
        self.session = open_session(self.options, self.log, self.stop_event)
        self._token = None
        self._look_for_a_twin()
        self._refuse_a_twin()
        self._entities.append(
            self.session.declare_queryable(
                keys.PARAMS.expr(self.robot, self.service), self._on_query
            )
        )
        self._health_pub = self.publisher(keys.HEALTH)
        self._log_pub = self.publisher(keys.LOG)
        self._log_handler = ZenohLogHandler(self)
        self.log.addHandler(self._log_handler)
        self.log.info(
            "%s up: robot=%s mode=%s connect=%s listen=%s",
            self.service,
            self.robot,
            self.options.mode,
            self.options.connect or "-",
            self.options.listen or "-",
        )
        if self.params is not None:
            self.log.info("%s config: %s", self.service, self.params.describe())
        self._health_thread = threading.Thread(
            target=self._health_loop, daemon=True, name=f"{self.service}-health"
        )
        self._health_thread.start()
        return self

    def _look_for_a_twin(self) -> None:
        """Whether this service already runs for this robot (its liveliness token
        answers), asked before the service starts its loops. A client asks its router
        once; a peer asks until ALREADY_ALIVE_WAIT_S, as the others are found by
        scouting."""
        key = keys.ALIVE.expr(self.robot, self.service)
        client = self.options.mode == "client"
        deadline = time.monotonic() + ALREADY_ALIVE_WAIT_S
        liveliness = self.session.liveliness()
        while True:
            wait = ALREADY_ALIVE_WAIT_S if client else ALREADY_ASK_S
            if any(r.ok is not None for r in liveliness.get(key, timeout=wait)):
                self._twin = key
                return
            if client or time.monotonic() >= deadline:
                return

    def _refuse_a_twin(self) -> None:
        """ConfigError (the session closed) when a twin answered: two gaits, or two
        sims, would both drive the one robot."""
        if self._twin:
            self.session.close()
            self.session = None
            raise ConfigError(
                f"{self.service} is already running for robot {self.robot!r} (its "
                f"liveliness token {self._twin} answers): a second would drive the same "
                "robot; stop the other one, or give this one another RAGNO_ROBOT"
            )

    def close(self) -> None:
        if self.session is None:
            return
        self.stop_event.set()
        self._state = Health.STATE_STOPPING
        try:
            self._publish_health()
        except Exception:  # noqa: BLE001 - closing goes on whatever happens
            pass
        self.log.removeHandler(self._log_handler)
        self._log_pub = None
        for ent in reversed(self._entities):
            try:
                ent.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self._entities.clear()
        try:
            if self._token is not None:
                self._token.undeclare()
        except Exception:  # noqa: BLE001
            pass
        self.session.close()
        self.session = None

    def ready(self) -> None:
        """Announce the service (liveliness token) once its inputs and outputs are declared.

        `ticks()`, `spin()` and the first publish on a service key call it.
        """
        if self._token is None and self.session is not None:
            self._token = self.session.liveliness().declare_token(
                keys.ALIVE.expr(self.robot, self.service)
            )
            self.log.info("%s ready", self.service)

    def spin(self) -> None:
        """Announce readiness and block until SIGINT/SIGTERM or stop()."""
        self.ready()
        self.stop_event.wait()

    def __enter__(self) -> Node:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def _on_signal(self, signum, _frame) -> None:
        self.log.info("%s: %s received, stopping", self.service, signal.Signals(signum).name)
        self.stop_event.set()

    @property
    def stopping(self) -> bool:
        return self.stop_event.is_set()

    def stop(self) -> None:
        self.stop_event.set()

    def sleep(self, seconds: float) -> bool:
        """Sleep unless stopped; True if the node is stopping."""
        return self.stop_event.wait(max(0.0, seconds))

    def ticks(self, rate_hz: float) -> Iterator[int]:
        """Yield at a fixed wall-clock rate until stopped (no drift, no catch-up bursts)."""
        self.ready()
        period = 1.0 / rate_hz
        nxt = time.monotonic()
        n = 0
        while not self.stop_event.is_set():
            yield n
            n += 1
            nxt += period
            delay = nxt - time.monotonic()
            if delay < -period:  # fell behind by more than a tick: re-anchor
                nxt = time.monotonic()
                delay = 0.0
            if self.stop_event.wait(max(0.0, delay)):
                break

    # -- time -------------------------------------------------------------------------
    def set_clock(self, clock: Callable[[], float]) -> None:
        """Use another clock (e.g. the sim's) for stamps and `now()`."""
        self._clock = clock

    def now(self) -> float:
        return self._clock()

    # -- pub/sub ----------------------------------------------------------------------
    def publisher(
        self, spec: KeySpec, service: str | None = None, validate: bool = True
    ) -> Publisher:
        """A typed publisher. `validate=False` skips the sender-side check for a hot path
        whose messages the producer builds itself (receivers always validate); commands
        to the robot keep it."""
        key = spec.expr(self.robot, service or (self.service if spec.per_service else None))
        pub = Publisher(self, spec, key, validate)
        self._entities.append(pub)
        return pub

    def subscribe(
        self,
        spec: KeySpec,
        callback: Callable[[Any], None],
        service: str | None = None,
        raw_key: bool = False,
        direct: bool = False,
    ):
        """Deliver validated messages of `spec` to `callback(msg)` (or `(msg, key)`).

        By default the callback runs on a Python thread of the subscription's own, which
        each message wakes. `direct` runs it on Zenoh's receiving thread instead: one
        wake-up less a message, for a short callback whose sender waits for what it
        starts (a lockstep tick); that thread receives nothing else meanwhile, and waits
        for the GIL while another thread holds it."""
        if spec.per_service and service is None:
            key = spec.wildcard(self.robot)
        else:
            key = spec.expr(self.robot, service)

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            k = str(sample.key_expr)
            try:
                codec.check_size(spec, len(sample.payload), k)  # before copying it
                msg = codec.decode(spec, sample.payload.to_bytes(), key=k)
            except codec.MessageError as exc:
                self._reject(k, exc)
                return
            try:
                if raw_key:
                    callback(msg, k)
                else:
                    callback(msg)
            except Exception:  # noqa: BLE001 - a bad callback must not kill the session
                self.log.exception("%s: callback for %s failed", self.service, k)

        handler = zenoh.handlers.Callback(on_sample, indirect=False) if direct else on_sample
        sub = self.session.declare_subscriber(key, handler)
        self._entities.append(sub)
        return sub

    def inbox(self, spec: KeySpec, service: str | None = None, maxlen: int = 10000) -> Inbox:
        """Validated messages of `spec`, queued for a loop to `get()`/`drain()` (Inbox)."""
        key = (
            spec.wildcard(self.robot)
            if spec.per_service and service is None
            else spec.expr(self.robot, service)
        )
        box = Inbox(self, spec, maxlen)
        self._entities.append(self.session.declare_subscriber(key, box._on_sample))
        return box

    def ring(self, spec: KeySpec, capacity: int = 4096, service: str | None = None) -> Ring:
        """The newest `capacity` messages of `spec`, held by Zenoh until the loop drains
        them (Ring): a command key's subscription that a flood cannot make cost the GIL."""
        key = (
            spec.wildcard(self.robot)
            if spec.per_service and service is None
            else spec.expr(self.robot, service)
        )
        ring = Ring(self, spec, key, capacity)
        self._entities.append(ring.sub)
        return ring

    def watch_alive(self, service: str, callback: Callable[[bool], None]) -> None:
        """`callback(alive)` whenever this robot's `service` announces itself (its liveliness
        token appears: True) or goes (it stopped or died: False); the present state first."""

        def on_sample(sample: zenoh.Sample) -> None:
            callback(sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(
            keys.ALIVE.expr(self.robot, service), on_sample, history=True
        )
        self._entities.append(sub)

    def raw_subscriber(self, key_expr: str, callback: Callable[[zenoh.Sample], None]):
        """A subscriber that gets the samples as they came (no decoding: the recorder's
        case), on this node's session and undeclared when the node closes."""
        sub = self.session.declare_subscriber(key_expr, callback)
        self._entities.append(sub)
        return sub

    def raw_publisher(self, key: str, qos: QoS | None = None, **overrides: Any):
        """A zenoh publisher of bytes on `key` with a registry QoS (and zenoh keyword
        overrides), undeclared when the node closes. Prefer `publisher()` for messages."""
        kwargs = _qos_kwargs(qos) if qos is not None else {}
        kwargs.update(overrides)
        pub = self.session.declare_publisher(key, **kwargs)
        self._entities.append(pub)
        return pub

    def latest(self, spec: KeySpec, service: str | None = None) -> Latest:
        holder = Latest()
        self.subscribe(spec, holder.set, service=service)
        return holder

    def _reject(self, key: str, exc: Exception) -> None:
        self.rejected[key] = self.rejected.get(key, 0) + 1
        now = time.monotonic()
        if now - self._last_reject_log.get(key, 0.0) > 1.0:
            self._last_reject_log[key] = now
            self.log.warning("%s (%d rejected on this key)", exc, self.rejected[key])


def run_main(main: Callable[..., int], *args: Any) -> int:
    """Run a service main, turning configuration errors into a clear exit 2."""
    try:
        return int(main(*args) or 0)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
