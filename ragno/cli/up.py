"""`ragno up`: run compose.yaml as local processes; the command line of ``ragno.launch.launcher``.

ragno up [-f compose.yaml] [-p PROFILE ...] [-s a,b | SERVICE ...] [--no-deps]
         [--dry-run] [-t GRACE] [--abort-on-failure] [--no-color] [--secure DIR]
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

import yaml

from ragno.config import ConfigError
from ragno.launch import preflight
from ragno.launch.compose import ComposeError
from ragno.launch.launcher import DEFAULT_GRACE, Stack
from ragno.launch.preflight import PreflightError
from ragno.runtime import secure


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("service", nargs="*", help="services to start (default: by profiles)")
    parser.add_argument("-f", "--file", help="compose file (default: ./compose.yaml or a parent's)")
    parser.add_argument(
        "-p",
        "--profile",
        action="append",
        default=[],
        help="activate a profile (repeatable or a,b; default: x-ragno."
        "default_profiles, i.e. sim; '*' for all)",
    )
    parser.add_argument(
        "-s",
        "--services",
        action="append",
        default=[],
        metavar="A,B",
        help="only these services, plus their dependencies",
    )
    parser.add_argument("--no-deps", action="store_true", help="do not start dependencies")
    parser.add_argument("--dry-run", action="store_true", help="print the resolved plan and exit")
    parser.add_argument(
        "-t",
        "--timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="grace between SIGTERM and SIGKILL on stop "
        f"(default: stop_grace_period, else {DEFAULT_GRACE:g})",
    )
    parser.add_argument(
        "--abort-on-failure",
        action="store_true",
        help="stop everything when a service fails without a restart",
    )
    parser.add_argument("--no-color", action="store_true", help="no colors in the output")
    parser.add_argument(
        "--secure",
        metavar="DIR",
        help="secure mode for every service and the router: mutual TLS, access control; "
        "certificates from `ragno secure init DIR` (or RAGNO_SECURE_DIR; docs/security.md)",
    )


def secure_env(directory: str | None) -> dict[str, str]:
    """RAGNO_SECURE_DIR for every process when `--secure DIR` (or the environment) says
    so, the directory checked first (a clear error rather than each service failing)."""
    directory = directory or os.environ.get(secure.ENV_DIR)
    if not directory:
        return {}
    directory = str(Path(directory).resolve())
    secure.check_dir(directory, secure.ROUTER_ROLE)
    return {secure.ENV_DIR: directory}


def run(args: argparse.Namespace) -> int:
    try:
        env = secure_env(args.secure)
    except ConfigError as exc:
        print(f"ragno up: {exc}", file=sys.stderr)
        return 2
    try:
        stack = Stack(
            args.file,
            env=env,
            profiles=args.profile,
            services=[*args.services, *args.service],
            no_deps=args.no_deps,
            grace=args.timeout,
            color=False if args.no_color else None,
            abort_on_failure=args.abort_on_failure,
        )
    except ComposeError as exc:
        print(f"ragno up: {exc}", file=sys.stderr)
        return 2
    if args.dry_run:
        for w in stack.warnings:
            print(f"# warning: {w}")
        print(
            yaml.safe_dump(
                stack.plan.describe(), sort_keys=False, width=120, default_flow_style=None
            ),
            end="",
        )
        return 0

    try:
        preflight.check(stack.plan, {**os.environ, **env})
    except PreflightError as exc:
        print(f"ragno up: {exc}", file=sys.stderr)
        return 2

    def on_signal(signum: int, _frame: object) -> None:
        stack.request_stop(signal.Signals(signum).name)

    handled = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    previous = {s: signal.signal(s, on_signal) for s in handled}
    try:
        stack.start(wait=False)
        stack.wait()
    finally:
        rc = stack.stop()
        for s, h in previous.items():
            signal.signal(s, h)
    return rc
