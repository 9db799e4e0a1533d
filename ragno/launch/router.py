"""`ragno router`: a Zenoh router through the Python binding, for hosts without zenohd."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

import zenoh

from ragno.config import ConfigError
from ragno.launch.acl_log import DenialLog
from ragno.runtime import priority, secure
from ragno.runtime.logs import setup_logging
from ragno.runtime.options import NodeOptions

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"
# "0" turns the secure router's denial log off (it reads a Zenoh record per message).
DENIAL_LOG_ENV = "RAGNO_DENIAL_LOG"


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {DEFAULT_LISTEN}, or RAGNO_ZENOH_LISTEN)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="another router to connect to (repeatable)",
    )
    parser.add_argument(
        "--no-multicast", action="store_true", help="do not answer multicast scouting"
    )
    parser.add_argument("--zenoh-config", metavar="FILE", help="Zenoh JSON5 configuration file")
    parser.add_argument(
        "--secure",
        metavar="DIR",
        help="secure mode: TLS only with mutual authentication and the access policy of "
        "schemas/keys.yaml, certificates from `ragno secure init DIR` (or RAGNO_SECURE_DIR)",
    )


def main(opts: NodeOptions) -> int:
    setup_logging()
    import logging

    # the router carries the control path's messages in real time (priority.py)
    priority.apply("router", priority.CONTROL)

    log = logging.getLogger("ragno.launch.router")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if opts.secure_dir and os.environ.get(DENIAL_LOG_ENV, "1") not in ("0", "false", "no"):
        DenialLog().start()  # refused messages as log lines (docs/security.md)
    try:
        session = zenoh.open(opts.zenoh_config_obj())
    except zenoh.ZError as exc:
        if "Address already in use" not in str(exc):
            raise
        print(
            f"ragno router: {', '.join(opts.listen)}: the port is already in use (another "
            "router or `ragno up` on this machine?); stop it or listen on another port",
            file=sys.stderr,
        )
        return 2
    if opts.secure_dir:
        log.info("secure mode: mutual TLS only, access control from %s", opts.secure_dir)
    try:
        log.info("zenoh router %s listening on %s", session.zid(), ", ".join(opts.listen))
        stop.wait()
        log.info("router stopping")
    finally:
        session.close()
    return 0


def run(args: argparse.Namespace) -> int:
    try:
        opts = NodeOptions.from_env({**os.environ, "RAGNO_ZENOH_MODE": "router"})
    except ConfigError as exc:
        print(f"ragno router: {exc}", file=sys.stderr)
        return 2
    opts.mode = "router"
    opts.listen = args.listen or opts.listen or [DEFAULT_LISTEN]
    opts.connect = args.connect or []
    opts.multicast = not args.no_multicast
    if args.zenoh_config:
        opts.zenoh_config = args.zenoh_config
    if args.secure:
        opts.secure_dir = args.secure
    try:
        opts.check()
        if opts.secure_dir:
            secure.check_dir(opts.secure_dir, secure.ROUTER_ROLE)
        priority.mode()  # a wrong RAGNO_PRIORITY is named before anything starts
    except ConfigError as exc:
        print(f"ragno router: {exc}", file=sys.stderr)
        return 2
    return main(opts)
