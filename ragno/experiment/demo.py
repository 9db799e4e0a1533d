"""`ragno demo` (what `make demo` runs): the kinematics sweep, then the stack walks and climbs."""

from __future__ import annotations

import argparse
import importlib
import sys


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default=None, help="output folder (default runs/<timestamp>)")
    parser.add_argument(
        "--sweep-only",
        action="store_true",
        help="only the kinematics workspace and stability sweep",
    )
    parser.add_argument(
        "--no-step-up",
        action="store_true",
        help="leave out the last part, the climb onto a 0.05 m step (~90 s of sim)",
    )


def run(args: argparse.Namespace) -> int:
    from ragno.robot import sweep

    print("== 1. kinematics: workspace, stride reach and stability sweep", flush=True)
    print(sweep.table(sweep.write_sweep()))
    if args.sweep_only:
        return 0
    try:
        demo_stack = importlib.import_module("ragno.experiment.demo_stack")
    except ModuleNotFoundError:
        print("(the full stack demo needs the sim and gait services)", file=sys.stderr)
        return 0
    parts = demo_stack.PARTS[:1] if args.no_step_up else demo_stack.PARTS
    return demo_stack.run_demo(args.out, parts)
