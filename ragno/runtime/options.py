"""Where and how a node connects: its options (environment, flags) and the Zenoh session."""

from __future__ import annotations

import argparse
import json
import logging
import os
import threading
import time
from dataclasses import dataclass, field

import zenoh

from ragno.config import ConfigError
from ragno.msgs import keys
from ragno.runtime import secure

MODES = ("peer", "client", "router")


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
