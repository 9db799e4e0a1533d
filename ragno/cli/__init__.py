"""The `ragno` command: one entry point, subcommands imported only when used."""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading

# name -> (module, one-line help). Each module defines `register(parser)` and
# `run(args) -> int`. Modules are imported lazily so `ragno --help` is instant and
# a broken optional part never takes the whole CLI down.
COMMANDS: dict[str, tuple[str, str]] = {
    "up": (
        "ragno.cli.up",
        "run compose.yaml as local processes (profiles, depends_on, restart)",
    ),
    "router": ("ragno.launch.router", "run a Zenoh router (for hosts without zenohd)"),
    "run": ("ragno.experiment.runner", "run a scenario on the stack and print its metrics"),
    "sweep": (
        "ragno.cli.sweep",
        "run a sweep spec's cases in lockstep, in parallel (or on Ray); table and plots",
    ),
    "sim": ("ragno.services.sim.main", "the MuJoCo simulator service"),
    "gait": ("ragno.services.gait.main", "the gait service: tripod, wave, ripple"),
    "planner": ("ragno.services.planner.main", "the trajectory planner service"),
    "reflex": ("ragno.services.reflex.main", "the reflex service (foot-switch events)"),
    "vision": ("ragno.services.vision.main", "camera obstacle detection"),
    "bridge": ("ragno.services.bridge.main", "Zenoh to the robot's serial link"),
    "hil": (
        "ragno.services.hil.main",
        "hardware in the loop: the firmware in simavr drives the sim",
    ),
    "record": ("ragno.services.recorder.main", "record ragno/** to MCAP"),
    "console": (
        "ragno.services.console.main",
        "the operator's web console: camera, map, teleoperation (http://127.0.0.1:8080)",
    ),
    "replay": ("ragno.record.replay", "republish an MCAP recording"),
    "view": ("ragno.view.live", "live Rerun view of the robot"),
    "foxglove": (
        "ragno.services.foxglove.main",
        "the robot live in the Foxglove app (WebSocket :8765); its Teleop panel drives",
    ),
    "kin": ("ragno.cli.kin", "kinematics tools: fk, ik, workspace sweep"),
    "bench": ("ragno.cli.bench", "run a benchmark from bench/ (ragno bench NAME --json)"),
    "demo": ("ragno.experiment.demo", "the demo: walk scenarios/demo.yaml on the simulator"),
    "params": ("ragno.cli.params", "get or set a running service's parameters"),
    "doctor": ("ragno.bringup.doctor", "bring-up check of the robot (or --profile hil)"),
    "calibrate": ("ragno.bringup.calibrate", "find the servo offsets; write the calibration file"),
    "secure": (
        "ragno.cli.secure",
        "secure mode: `init DIR` makes the CA and role certificates (mutual TLS, access control)",
    ),
}


def _top_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ragno",
        description="Ragno hexapod control stack. `ragno COMMAND --help` for each command.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="commands:\n" + "\n".join(f"  {n:<9} {h}" for n, (_, h) in COMMANDS.items()),
    )
    p.add_argument("command", nargs="?", help="one of the commands below")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    top = _top_parser()
    if not argv or argv[0] in ("-h", "--help"):
        top.print_help()
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        top.print_usage(sys.stderr)
        print(f"ragno: unknown command {name!r}; known: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    module_name, help_text = COMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            print(
                f"ragno {name}: not available in this build ({module_name} missing)",
                file=sys.stderr,
            )
            return 2
        raise
    parser = argparse.ArgumentParser(prog=f"ragno {name}", description=help_text)
    module.register(parser)
    args = parser.parse_args(rest)
    _exit_cleanly_on_termination()
    try:
        return int(module.run(args) or 0)
    except KeyboardInterrupt:
        return 130


def _exit_cleanly_on_termination() -> None:
    """SIGTERM and SIGHUP stop the stacks the command started (each service gets its stop
    signal and grace, so the hil's bridge says goodbye) and end it through its `finally`
    blocks, as Ctrl-C does: Python's default would die at once, leaving the services to
    PR_SET_PDEATHSIG's SIGKILL and their own children behind. A service's Node sets its
    own handlers over these."""

    def leave(signum: int, _frame: object) -> None:
        launcher = sys.modules.get("ragno.launch.launcher")
        if launcher is not None:
            launcher.stop_live_stacks()
        main = threading.main_thread()
        if any(t is not main and t.is_alive() and not t.daemon for t in threading.enumerate()):
            # A bench's worker threads are inside runs that would go on to their ends (the
            # interpreter joins them before it exits): their stacks are stopped, so leave.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(128 + signum)
        raise SystemExit(128 + signum)

    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) is signal.SIG_DFL:
            signal.signal(sig, leave)


if __name__ == "__main__":
    sys.exit(main())
