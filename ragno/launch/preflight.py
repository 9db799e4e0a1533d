"""Before `ragno up` starts anything: the router's ports free, and the robot not already alive.

A second `ragno up` on one machine would otherwise find its router failing on the busy port,
while its health check (a TCP connect) is answered by the first stack's router: its sim,
gait and reflex would join the first robot under the same name and drive it. Both checks
raise `PreflightError` with what is in the way and what to do.
"""

from __future__ import annotations

import errno
import re
import socket
import time
from collections.abc import Iterable, Mapping

import zenoh

from ragno.launch.compose import Plan
from ragno.msgs import keys
from ragno.runtime.options import NodeOptions

ROUTER = "router"
# tcp/HOST:PORT or tcp/[v6]:PORT in a listen argument
_TCP = re.compile(r"^tcp/(\[[^\]]+\]|[^:/]+):(\d+)$")
ALIVE_WAIT_S = 1.5  # the liveliness answers of a robot on this machine or the LAN
SCOUT_S = 0.5  # a peer's multicast scouting before it asks


class PreflightError(RuntimeError):
    """Something already holds what this stack needs; the message says what and what to do."""


def listen_endpoints(argv: Iterable[str]) -> list[str]:
    """The `--listen` endpoints of a router command line."""
    args, out = list(argv), []
    for i, a in enumerate(args):
        if a == "--listen" and i + 1 < len(args):
            out.append(args[i + 1])
        elif a.startswith("--listen="):
            out.append(a.split("=", 1)[1])
    return out


def port_in_use(host: str, port: int) -> bool:
    """True when a TCP listener holds host:port on this machine (a bind would fail)."""
    host = host.strip("[]")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return True
            raise PreflightError(f"cannot check port {host}:{port}: {exc.strerror}") from None
    return False


def check_ports(plan: Plan) -> None:
    """PreflightError when a port the plan's router listens on is already taken."""
    svc = plan.services.get(ROUTER)
    if svc is None:
        return
    for ep in listen_endpoints(svc.argv):
        m = _TCP.match(ep)
        if m and port_in_use(m.group(1), int(m.group(2))):
            raise PreflightError(
                f"port {m.group(2)} ({ep}, the router's) is already in use on this machine: "
                "another `ragno up` or router runs here. Stop it, or start this stack on "
                "another port and robot name (RAGNO_ZENOH_PORT=7448 RAGNO_ROBOT=ragno2)"
            )


def robot_of(plan: Plan, env: Mapping[str, str]) -> tuple[str, NodeOptions] | None:
    """(robot name, the Zenoh options its services use), from the first ragno service."""
    for name, svc in plan.services.items():
        if name != ROUTER and "RAGNO_ROBOT" in svc.environment:
            opts = NodeOptions.from_env({**env, **svc.environment})
            return opts.robot, opts
    return None


def alive_services(opts: NodeOptions, robot: str, router_planned: bool) -> list[str]:
    """The services of `robot` alive now: through the planned services' router when it
    runs already, else as a peer on this machine and the LAN (multicast scouting)."""
    if router_planned:  # no router of ours yet: look around as a peer
        opts = NodeOptions(robot=robot, mode="peer", multicast=True)
    session = zenoh.open(opts.zenoh_config_obj())
    try:
        if router_planned:
            time.sleep(SCOUT_S)
        names = set()
        replies = session.liveliness().get(keys.ALIVE.wildcard(robot), timeout=ALIVE_WAIT_S)
        for reply in replies:
            if reply.ok is not None:
                names.add(str(reply.ok.key_expr).rsplit("/", 1)[-1])
        return sorted(names)
    finally:
        session.close()


def check_robot(plan: Plan, env: Mapping[str, str]) -> None:
    """PreflightError when services of this plan already run for its robot name."""
    found = robot_of(plan, env)
    if found is None:
        return
    robot, opts = found
    if opts.secure_dir and ROUTER in plan.services:
        return  # a plain peer reaches no secure robot; the port check covers this machine
    clash = sorted(set(alive_services(opts, robot, ROUTER in plan.services)) & set(plan.services))
    if clash:
        raise PreflightError(
            f"robot {robot!r} is already running {', '.join(clash)} (their liveliness "
            "tokens answer): a second stack would drive the same robot. Stop the other "
            "one, or give this one another name (RAGNO_ROBOT=...)"
        )


def check(plan: Plan, env: Mapping[str, str]) -> None:
    """Both checks, ports first (a busy port is the common case and the faster test)."""
    check_ports(plan)
    check_robot(plan, env)
