"""A service's command-line entry, written once: `ragno <name>` flags, settings, node options.

Every `services/<name>/main.py` ends with

    register, run = entry("reflex", ReflexSettings, main)

`register(parser)` adds the settings' flags (and `--config FILE`) and the Zenoh flags;
`run(args)` merges the settings (defaults < file < `RAGNO_<SERVICE>_<KEY>` < flags),
calls `check(settings)` when given (a service that can refuse settings its fields alone
cannot: the gait's engine), then `main(settings, node_options)`. A service on the control
path (`priority=ROBOT` or `CONTROL`) first raises its CPU priority
(ragno/runtime/priority.py). A `ConfigError`
anywhere in that becomes a one-line error and exit status 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from ragno.config import S, add_config_args, config_from_args
from ragno.runtime import priority as prio
from ragno.runtime.node import run_main
from ragno.runtime.options import NodeOptions, add_node_args, node_options_from_args

Register = Callable[[argparse.ArgumentParser], None]
Run = Callable[[argparse.Namespace], int]


def entry(
    service: str,
    settings: type[S],
    main: Callable[[S, NodeOptions], int],
    check: Callable[[S], object] | None = None,
    priority: str = prio.NORMAL,
) -> tuple[Register, Run]:
    """The (register, run) pair `ragno.cli` calls for the service `service`."""

    def register(parser: argparse.ArgumentParser) -> None:
        add_config_args(parser, settings)
        add_node_args(parser)

    def run(args: argparse.Namespace) -> int:
        def go() -> int:
            cfg = config_from_args(settings, service, args)
            prio.apply(service, priority, lockstep=not prio.has_deadline(cfg))
            if check is not None:
                check(cfg)
            return main(cfg, node_options_from_args(args))

        return run_main(go)

    return register, run
