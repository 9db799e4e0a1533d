"""`ragno sweep SPEC.yaml`: every case of a sweep spec in lockstep, in parallel; table and plots.

    ragno sweep scenarios/sweeps/gaits-ground.yaml --workers 2
    ragno sweep --resume runs/sweep-20261217-130000          # goes on where it stopped
    ragno sweep SPEC.yaml --ray 127.0.0.1:6379                # the same cases on a Ray cluster

The spec format and the outputs are in docs/sweeps.md.
"""

from __future__ import annotations

import argparse
import signal
import sys
import textwrap
import time
from pathlib import Path

from ragno import REPO

BAR = 24  # characters of the progress bar


def register(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = (
        textwrap.fill(
            "Writes into the output folder: results.jsonl (one line per case as it ends), "
            "results.csv and results.parquet, plots/*.png and overview.png, summary.json, "
            "cases/<id>.yaml and logs/<id>.log. Exit 0 when every case ran, 1 when one failed "
            "or timed out (the table says which), 2 for a bad spec. The spec format: "
            "docs/sweeps.md.",
            78,
        )
        + "\n\nexamples:\n"
        + "\n".join("  " + ln.strip() for ln in __doc__.splitlines()[2:5])
    )
    parser.add_argument("spec", nargs="?", help="sweep spec (YAML, docs/sweeps.md)")
    parser.add_argument(
        "--out", metavar="DIR", help="output folder (default runs/sweep-<timestamp>)"
    )
    parser.add_argument(
        "--resume",
        metavar="DIR",
        help="go on with the sweep in DIR: cases already there are skipped (SPEC optional)",
    )
    parser.add_argument(
        "--retry-failed",
        action="store_true",
        help="with --resume, run again the cases that failed or timed out",
    )
    parser.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="cases at once (default: the CPU count; with --ray: as many as the cluster schedules)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        metavar="S",
        help="wall-clock limit of one case once its stack is up (default: the spec's, else "
        "60 + 20 x duration)",
    )
    parser.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="run the cases as Ray tasks: HOST:PORT of `ray start --head`, ray://HOST:PORT, "
        "or `local` (needs the extra: pip install 'ragno[cluster]')",
    )
    parser.add_argument(
        "--retries",
        type=int,
        default=1,
        metavar="N",
        help="run a failed case again up to N times (a stack that did not come up on a "
        "loaded machine); not a timed-out one (default 1)",
    )
    parser.add_argument("--list", action="store_true", help="print the cases and stop")


def run(args: argparse.Namespace) -> int:
    from ragno.experiment import sweep
    from ragno.experiment.sweep_spec import SpecError, load_spec

    if args.workers is not None and args.workers < 1:
        print("ragno sweep: --workers must be at least 1", file=sys.stderr)
        return 2
    if args.retries < 0:
        print("ragno sweep: --retries must be 0 or more", file=sys.stderr)
        return 2
    spec_path = args.spec
    if spec_path is None and args.resume:
        try:
            spec_path = sweep.spec_path_of(Path(args.resume))
        except FileNotFoundError as exc:
            print(f"ragno sweep: {exc}", file=sys.stderr)
            return 2
    if spec_path is None:
        print("ragno sweep: give a SPEC file (or --resume DIR)", file=sys.stderr)
        return 2
    try:
        spec = load_spec(spec_path)
    except SpecError as exc:
        print(f"ragno sweep: bad spec: {exc}", file=sys.stderr)
        return 2
    if args.list:
        for c in spec.cases:
            print(f"{c.index:4d}  {c.id}  {c.label()}")
        return 0
    out = Path(args.resume or args.out or REPO / "runs" / time.strftime("sweep-%Y%m%d-%H%M%S"))
    backend = (
        f"ray {args.ray}" if args.ray else f"{args.workers or sweep.default_workers()} workers"
    )
    print(f"sweep {spec.name}: {len(spec.cases)} cases, {backend}, into {out}", file=sys.stderr)
    bar = Progress(sys.stderr)
    signal.signal(signal.SIGTERM, _interrupt)  # stopped like Ctrl-C: its cases end too
    try:
        res = sweep.run_sweep(
            spec,
            out,
            workers=args.workers,
            ray_address=args.ray,
            timeout=args.timeout,
            resume=bool(args.resume),
            retry_failed=args.retry_failed,
            retries=args.retries,
            progress=bar.update,
        )
    except FileExistsError as exc:
        print(f"ragno sweep: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\nragno sweep: interrupted; go on with --resume {out}", file=sys.stderr)
        return 130
    except (RuntimeError, ConnectionError) as exc:  # Ray missing, its cluster unreachable
        print(f"ragno sweep: {exc}", file=sys.stderr)
        return 2
    bar.finish()
    _report(res)
    return 0 if res.count("ok") == len(res.rows) == len(spec.cases) else 1


def _interrupt(signum, _frame) -> None:
    raise KeyboardInterrupt


def _report(res) -> None:
    print(
        f"{len(res.rows)} cases: {res.count('ok')} ok, {res.count('failed')} failed, "
        f"{res.count('timeout')} timed out; {res.ran} run now in {_hms(res.wall_s)}"
    )
    for r in res.rows:
        if r["status"] != "ok":
            print(f"  case {r['index']} {r['case']}: {r['status']}: {r['error']}")
    for f in res.files:
        print(f"  {f}")
    if res.plots_note:
        print(f"  {res.plots_note}")


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Progress:
    """A progress bar with the time left (estimated from the cases finished so far);
    one line per case when the output is not a terminal."""

    def __init__(self, stream):
        self.stream, self.t0 = stream, time.monotonic()
        self.tty = stream.isatty()
        self.counts = {"ok": 0, "failed": 0, "timeout": 0}

    def update(self, total: int, done: int, row: dict) -> None:
        if row:
            self.counts[row["status"]] = self.counts.get(row["status"], 0) + 1
        elapsed = time.monotonic() - self.t0
        left = f"~{_hms(elapsed / done * (total - done))}" if done else "?"
        fill = int(BAR * done / total) if total else BAR
        counts = " ".join(f"{k} {v}" for k, v in self.counts.items())
        line = (
            f"[{'#' * fill}{'.' * (BAR - fill)}] {done}/{total}  {counts}  "
            f"elapsed {_hms(elapsed)}  left {left}"
        )
        if row and not self.tty:
            extra = f"  case {row.get('index')}: {row['status']} in {row.get('wall_s')} s"
            self.stream.write(line + extra + "\n")
        elif self.tty:
            self.stream.write("\r" + line + "\x1b[K")
        self.stream.flush()

    def finish(self) -> None:
        if self.tty:
            self.stream.write("\n")
