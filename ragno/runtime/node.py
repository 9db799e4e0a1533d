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
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import zenoh

from ragno.config import ConfigError, Settings
from ragno.msgs import Health, Log, keys
from ragno.msgs.keyspec import KeySpec, QoS
from ragno.runtime import codec, secure
from ragno.runtime.endpoints import Inbox, Latest, Publisher, Ring, _qos_kwargs
from ragno.runtime.rejects import RejectRate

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

MODES = ("peer", "client", "router")
_LOG_LEVEL = {
    logging.DEBUG: 1,
    logging.INFO: 2,
    logging.WARNING: 3,
    logging.ERROR: 4,
    logging.CRITICAL: 5,
}


# How long (s) a starting node waits for a node of the same service and robot to answer
ALREADY_ALIVE_WAIT_S = 0.5
ALREADY_ASK_S = 0.1  # one question of a peer's, repeated until then


@dataclass
class NodeOptions:
    """Where and how a node connects. From RAGNO_* environment variables and flags."""

    robot: str = keys.ROBOT_DEFAULT
    mode: str = "peer"  # peer | client | router
    connect: list[str] = field(default_factory=list)  # e.g. tcp/10.0.0.2:7447
    listen: list[str] = field(default_factory=list)
    zenoh_config: str | None = None  # a Zenoh JSON5 config file, applied first
    multicast: bool = True  # multicast scouting (peers find each other)
    health_period: float = 1.0
    secure_dir: str | None = None  # mutual TLS and access control (ragno.runtime.secure)
    role: str | None = None  # the certificate used in secure mode (default: the service)

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None) -> NodeOptions:
        env = os.environ if env is None else env
        split = lambda s: [e.strip() for e in s.split(",") if e.strip()]  # noqa: E731
        opts = cls(
            robot=env.get("RAGNO_ROBOT", keys.ROBOT_DEFAULT),
            mode=env.get("RAGNO_ZENOH_MODE", "peer"),
            connect=split(env.get("RAGNO_ZENOH_CONNECT", "")),
            listen=split(env.get("RAGNO_ZENOH_LISTEN", "")),
            zenoh_config=env.get("RAGNO_ZENOH_CONFIG") or None,
            multicast=env.get("RAGNO_ZENOH_MULTICAST", "1").lower() not in ("0", "false", "no"),
            secure_dir=env.get(secure.ENV_DIR) or None,
            role=env.get(secure.ENV_ROLE) or None,
        )
        opts.check()
        return opts

    def check(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(
                f"zenoh mode {self.mode!r} is not one of {', '.join(MODES)} "
                "(RAGNO_ZENOH_MODE / --zenoh-mode)"
            )
        if not self.robot or "/" in self.robot or "*" in self.robot:
            raise ConfigError(f"robot name {self.robot!r}: one path segment, no wildcards")
        for ep in self.connect + self.listen:
            if "/" not in ep:
                raise ConfigError(f"zenoh endpoint {ep!r} should look like tcp/host:port")
        if self.secure_dir:
            secure.normalize(self)
        if self.zenoh_config and not os.path.isfile(self.zenoh_config):
            raise ConfigError(f"zenoh config file {self.zenoh_config} does not exist")
        if self.mode == "client" and not self.connect:
            raise ConfigError(
                "client mode needs a router to connect to "
                "(RAGNO_ZENOH_CONNECT=tcp/host:7447 or --connect)"
            )

    def zenoh_config_obj(self) -> zenoh.Config:
        conf = zenoh.Config.from_file(self.zenoh_config) if self.zenoh_config else zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        if self.connect:
            conf.insert_json5("connect/endpoints", json.dumps(self.connect))
        if self.listen:
            conf.insert_json5("listen/endpoints", json.dumps(self.listen))
        if not self.multicast:
            conf.insert_json5("scouting/multicast/enabled", "false")
        if self.secure_dir:
            role = secure.ROUTER_ROLE if self.mode == "router" else self.role
            secure.check_dir(self.secure_dir, role or "")
            secure.apply(conf, self.secure_dir, role, router=self.mode == "router")
        return conf


def open_session(
    opts: NodeOptions, log: logging.Logger | None = None, stop: threading.Event | None = None
) -> zenoh.Session:
    """Open a Zenoh session; a client waits (up to RAGNO_ZENOH_WAIT s, default 30) for its
    router so that services may start before the router in any order."""
    wait = float(os.environ.get("RAGNO_ZENOH_WAIT", "30"))
    deadline = time.monotonic() + wait
    delay = 0.1
    while True:
        try:
            return zenoh.open(opts.zenoh_config_obj())
        except zenoh.ZError as exc:
            if (
                opts.mode != "client"
                or time.monotonic() + delay > deadline
                or (stop is not None and stop.is_set())
            ):
                raise ConfigError(
                    f"cannot open a Zenoh {opts.mode} session (connect={opts.connect}): {exc}"
                ) from None
            if log:
                log.info("waiting for the router at %s ...", ", ".join(opts.connect))
            time.sleep(delay)
            delay = min(1.0, delay * 2)


def add_node_args(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group(
        "zenoh (defaults from RAGNO_ROBOT, RAGNO_ZENOH_MODE, "
        "RAGNO_ZENOH_CONNECT, RAGNO_ZENOH_LISTEN, RAGNO_ZENOH_CONFIG)"
    )
    g.add_argument("--robot", help="robot name, the key prefix ragno/<robot>/ (default ragno1)")
    g.add_argument("--zenoh-mode", choices=MODES, help="peer (default), client or router")
    g.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument("--listen", action="append", metavar="ENDPOINT", help="endpoint to listen on")
    g.add_argument("--zenoh-config", metavar="FILE", help="Zenoh JSON5 configuration file")
    g.add_argument(
        "--secure",
        metavar="DIR",
        help=f"secure mode: mutual TLS to the router with the certificates of `ragno secure "
        f"init DIR` (or {secure.ENV_DIR}; docs/security.md)",
    )


def node_options_from_args(args: argparse.Namespace) -> NodeOptions:
    opts = NodeOptions.from_env()
    if getattr(args, "robot", None):
        opts.robot = args.robot
    if getattr(args, "zenoh_mode", None):
        opts.mode = args.zenoh_mode
    if getattr(args, "connect", None):
        opts.connect = list(args.connect)
    if getattr(args, "listen", None):
        opts.listen = list(args.listen)
    if getattr(args, "zenoh_config", None):
        opts.zenoh_config = args.zenoh_config
    if getattr(args, "secure", None):
        opts.secure_dir = args.secure
    opts.check()
    return opts


class _ZenohLogHandler(logging.Handler):
    def __init__(self, node: Node):
        super().__init__(logging.INFO)
        self.node = node
        self._busy = threading.local()

    def emit(self, record: logging.LogRecord) -> None:
        if getattr(self._busy, "on", False) or self.node._log_pub is None:
            return
        self._busy.on = True
        try:
            msg = Log(
                level=_LOG_LEVEL.get(record.levelno, 2),
                message=record.getMessage(),
                name=self.node.service,
                file=record.pathname,
                line=record.lineno,
            )
            self.node._log_pub.put(msg)
        except Exception:  # noqa: BLE001 - logging must never take a service down
            pass
        finally:
            self._busy.on = False


class Node:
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
        self._log_handler = _ZenohLogHandler(self)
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

    # -- health and stats -------------------------------------------------------------
    def add_stat(self, name: str, fn: Callable[[], float]) -> None:
        """A figure reported in every health message (a rate, a counter, a latency)."""
        self._stats[name] = fn

    def set_health(self, state: int, detail: str = "") -> None:
        self._degraded_by_rejects = False  # the service's own word stands
        if (state, detail) != (self._state, self._detail):
            self._state, self._detail = state, detail
            self._publish_health()

    def _follow_rejects(self) -> None:
        """Degrade an OK health while messages are rejected fast; OK again once they stop."""
        why = self._reject_rate.update(self.rejected, time.monotonic())
        if why and (self._state == Health.STATE_OK or self._degraded_by_rejects):
            self._state, self._detail = Health.STATE_DEGRADED, why
            self._degraded_by_rejects = True
        elif not why and self._degraded_by_rejects:
            self._degraded_by_rejects = False
            if self._state == Health.STATE_DEGRADED:
                self._state, self._detail = Health.STATE_OK, ""

    def _publish_health(self) -> None:
        h = Health(
            service=self.service,
            state=self._state,
            detail=self._detail,
            uptime=time.monotonic() - self._started,
        )
        for name, fn in self._stats.items():
            try:
                v = float(fn())
                if v == v and abs(v) != float("inf"):
                    h.stats[name] = v
            except Exception:  # noqa: BLE001
                pass
        for k, n in self.rejected.items():
            h.rejected[k] = n
        self._health_pub.put(h, stamp=time.time())

    def _health_loop(self) -> None:
        if self._state == Health.STATE_STARTING:
            self._state = Health.STATE_OK
        while not self.stop_event.wait(self.options.health_period):
            try:
                self._follow_rejects()
                self._publish_health()
            except Exception:  # noqa: BLE001 - the session may be closing
                return

    # -- parameters -------------------------------------------------------------------
    def on_params(self, fn: Callable[[Settings], None]) -> None:
        """Call `fn(new_config)` when a validated parameter change arrives (before it applies)."""
        self._on_params = fn

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            if payload:
                if self.params is None:
                    raise ConfigError(f"{self.service} has no settable parameters")
                try:
                    changes = json.loads(payload)
                except json.JSONDecodeError as exc:
                    raise ConfigError(f"parameters must be a JSON object ({exc})") from None
                if not isinstance(changes, dict):
                    raise ConfigError("parameters must be a JSON object")
                new = self.params.updated(changes, source=f"{self.service} params")
                if self._on_params:
                    self._on_params(new)
                self.params = new
                self.log.info("%s parameters set: %s", self.service, changes)
            body = {
                "service": self.service,
                "params": self.params.to_dict() if self.params is not None else {},
            }
            query.reply(query.key_expr, json.dumps(body))
        except (ConfigError, ValueError) as exc:
            query.reply_err(json.dumps({"error": str(exc)}))
        except Exception as exc:  # noqa: BLE001
            self.log.exception("parameter query failed")
            query.reply_err(json.dumps({"error": f"internal error: {exc}"}))


_LOGGING_READY = False


def setup_logging(level: str | None = None) -> None:
    """One log format for every service (stderr; the launcher prefixes service names)."""
    global _LOGGING_READY
    if _LOGGING_READY:
        return
    _LOGGING_READY = True
    logging.basicConfig(
        level=getattr(
            logging, (level or os.environ.get("RAGNO_LOG", "INFO")).upper(), logging.INFO
        ),
        format="%(asctime)s.%(msecs)03d %(levelname)-5s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
        stream=sys.stderr,
    )


def run_main(main: Callable[..., int], *args: Any) -> int:
    """Run a service main, turning configuration errors into a clear exit 2."""
    try:
        return int(main(*args) or 0)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
