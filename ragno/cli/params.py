"""`ragno params`: list running services, read or change a service's parameters."""

from __future__ import annotations

import argparse
import json
import sys
import time

import zenoh  # noqa: F401 - the session type in signatures

from ragno.config import ConfigError
from ragno.msgs import keys
from ragno.runtime.options import add_node_args, node_options_from_args, open_session

OPERATOR = "operator"  # the role of a person at the command line, in secure mode


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("service", nargs="?", help="service name (omit with --list)")
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        default=[],
        help="change a parameter (repeatable); values are JSON or strings",
    )
    parser.add_argument("--list", action="store_true", help="list the services alive now")
    parser.add_argument(
        "--ping",
        action="store_true",
        help="exit 0 if the service answers, 1 otherwise (a health check)",
    )
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds to wait (2)")
    add_node_args(parser)


def _value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def query(
    session: zenoh.Session, robot: str, service: str, changes: dict | None, timeout: float
) -> dict:
    """Ask one service for its parameters (setting `changes` first). Raises on error.

    A fresh peer session needs a moment to find the others, so an unanswered query is
    repeated (queries are idempotent: a set sends the same values again) until `timeout`.
    """
    payload = json.dumps(changes) if changes else None
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        replies = session.get(
            keys.PARAMS.expr(robot, service), payload=payload, timeout=max(0.05, min(0.5, left))
        )
        for reply in replies:
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
            err = json.loads(reply.err.payload.to_bytes()).get("error", "error")
            raise ConfigError(err)
        if time.monotonic() >= deadline:
            raise TimeoutError(
                f"service {service!r} did not answer within {timeout} s "
                f"(is it running for robot {robot!r}? `ragno params --list`)"
            )


def alive(session: zenoh.Session, robot: str, timeout: float = 1.0) -> list[str]:
    """Services whose liveliness token is visible now (waits `timeout` for answers)."""
    prefix = keys.ALIVE.wildcard(robot)
    names = []
    for reply in session.liveliness().get(prefix, timeout=timeout):
        if reply.ok is not None:
            names.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    return sorted(set(names))


LIST_ASK_S = 0.5  # one liveliness question of --list


def _list(session: zenoh.Session, opts, timeout: float) -> int:
    """`--list`: the services alive, one a line; none is said (exit 1), not left blank."""
    # asked again until the deadline: a peer's first question can precede its scouting
    deadline = time.monotonic() + timeout
    names = alive(session, opts.robot, min(LIST_ASK_S, timeout))
    while not names and time.monotonic() < deadline:
        names = alive(session, opts.robot, max(0.05, min(LIST_ASK_S, deadline - time.monotonic())))
    for name in names:
        print(name)
    if names:
        return 0
    where = ", ".join(opts.connect) if opts.connect else "peers found by multicast scouting"
    print(
        f"ragno params: no service of robot {opts.robot!r} is alive (asked {where} for "
        f"{timeout:g} s): is the stack up, and are RAGNO_ROBOT and RAGNO_ZENOH_CONNECT right?",
        file=sys.stderr,
    )
    return 1


def run(args: argparse.Namespace) -> int:
    opts = node_options_from_args(args)
    if opts.secure_dir and not opts.role:
        # A health check presents the service's own certificate (compose runs it in that
        # service's container); a person is the operator (docs/security.md).
        opts.role = args.service if args.ping and args.service else OPERATOR
    if not args.list and not args.service:
        print("ragno params: name a service, or use --list", file=sys.stderr)
        return 2
    changes = {}
    for item in args.set:
        if "=" not in item:
            print(f"ragno params: --set {item!r}: expected KEY=VALUE", file=sys.stderr)
            return 2
        k, v = item.split("=", 1)
        changes[k.strip()] = _value(v)
    try:
        session = open_session(opts)
    except ConfigError as exc:
        print(f"ragno params: {exc}", file=sys.stderr)
        return 1
    try:
        if args.list:
            return _list(session, opts, args.timeout)
        try:
            body = query(session, opts.robot, args.service, changes, args.timeout)
        except TimeoutError as exc:
            if not args.ping:
                print(f"ragno params: {exc}", file=sys.stderr)
            return 1
        except ConfigError as exc:
            print(f"ragno params: {args.service} refused: {exc}", file=sys.stderr)
            return 1
        if not args.ping:
            print(json.dumps(body["params"], indent=2, sort_keys=True))
        return 0
    finally:
        session.close()
