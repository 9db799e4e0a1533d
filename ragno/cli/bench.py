"""`ragno bench NAME [ARGS]`: run bench/bench_NAME.py (figures and ratios, --json for machines)."""

from __future__ import annotations

import argparse
import runpy
import sys

from ragno import REPO

BENCH_DIR = REPO / "bench"


def _names() -> list[str]:
    return sorted(p.stem[len("bench_") :] for p in BENCH_DIR.glob("bench_*.py"))


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", nargs="?", help="benchmark: " + (", ".join(_names()) or "none"))
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="arguments for the benchmark")


def run(args: argparse.Namespace) -> int:
    if not args.name:
        print("benchmarks: " + ", ".join(_names()))
        return 0
    path = BENCH_DIR / f"bench_{args.name}.py"
    if not path.is_file():
        print(
            f"ragno bench: no benchmark {args.name!r}; known: {', '.join(_names())}",
            file=sys.stderr,
        )
        return 2
    sys.argv = [str(path), *args.rest]
    try:
        runpy.run_path(str(path), run_name="__main__")
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 1
    return 0
