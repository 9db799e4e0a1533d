"""`ragno router`: a Zenoh router through the Python binding, for hosts without zenohd."""

from __future__ import annotations

import argparse
import signal
import threading

import zenoh

from ragno.runtime.node import NodeOptions, setup_logging

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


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


def main(opts: NodeOptions) -> int:
    setup_logging()
    import logging

    log = logging.getLogger("ragno.launch.router")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    session = zenoh.open(opts.zenoh_config_obj())
    try:
        log.info("zenoh router %s listening on %s", session.zid(), ", ".join(opts.listen))
        stop.wait()
        log.info("router stopping")
    finally:
        session.close()
    return 0


def run(args: argparse.Namespace) -> int:
    opts = NodeOptions.from_env()
    opts.mode = "router"
    opts.listen = args.listen or opts.listen or [DEFAULT_LISTEN]
    opts.connect = args.connect or []
    opts.multicast = not args.no_multicast
    if args.zenoh_config:
        opts.zenoh_config = args.zenoh_config
    opts.check()
    return main(opts)
