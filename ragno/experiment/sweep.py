"""A sweep (docs/sweeps.md): every case of a spec in lockstep, in parallel, into one table.

Cases run on a local pool of `workers` (each a whole stack: sweep_case.run_case) or as
Ray tasks (sweep_ray). Each finished case is appended at once to `results.jsonl` in the
output directory, so a sweep interrupted and started again with the same directory
skips the cases it already has (by content: a case's id is a hash of its scenario).
At the end the table (sweep_table) and the plots (sweep_plot) are written from every
row of the spec, and `summary.json` says how many cases ran, failed and how long it took.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import shutil
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from ragno.experiment import sweep_case, sweep_plot, sweep_table
from ragno.experiment.sweep_spec import Case, SweepSpec

RESULTS = "results.jsonl"
SWEEP_FILE = "sweep.json"


@dataclass
class SweepResult:
    out_dir: Path
    rows: list[dict]  # the flat table rows, in case order
    ran: int  # cases run now (the others were already done)
    wall_s: float
    files: list[Path]
    plots_note: str = ""

    def count(self, status: str) -> int:
        return sum(1 for r in self.rows if r["status"] == status)


def prepare(spec: SweepSpec, out_dir: Path, resume: bool) -> None:
    """The output directory with the spec and the list of cases; refuses to mix sweeps."""
    if out_dir.exists() and not resume and any(out_dir.iterdir()):
        raise FileExistsError(f"{out_dir} is not empty: resume it with --resume {out_dir}")
    out_dir.mkdir(parents=True, exist_ok=True)
    if spec.source and Path(spec.source).is_file():
        shutil.copyfile(spec.source, out_dir / "spec.yaml")
    meta = {
        "name": spec.name,
        "spec": str(Path(spec.source).resolve()) if Path(spec.source).is_file() else spec.source,
        "base": str(spec.base),
        "params": spec.params,
        "cases": [{"index": c.index, "case": c.id, "params": c.params} for c in spec.cases],
    }
    (out_dir / SWEEP_FILE).write_text(json.dumps(meta, indent=1) + "\n")
    (out_dir / "cases").mkdir(exist_ok=True)
    for c in spec.cases:
        (out_dir / "cases" / f"{c.id}.yaml").write_text(c.text)


def spec_path_of(out_dir: Path) -> str:
    """The spec a sweep directory was made from (for --resume without a spec)."""
    try:
        return json.loads((out_dir / SWEEP_FILE).read_text())["spec"]
    except (OSError, ValueError, KeyError):
        raise FileNotFoundError(f"{out_dir} has no {SWEEP_FILE}: not a sweep directory") from None


def finished(out_dir: Path) -> dict[str, dict]:
    """The rows already in results.jsonl, by case id (a line cut by a kill is ignored)."""
    path = out_dir / RESULTS
    rows: dict[str, dict] = {}
    if not path.is_file():
        return rows
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue
        rows[row["case"]] = row
    return rows


def run_sweep(
    spec: SweepSpec,
    out_dir: Path,
    workers: int | None = None,
    ray_address: str | None = None,
    timeout: float | None = None,
    resume: bool = False,
    retry_failed: bool = False,
    retries: int = 1,
    progress: Callable[[int, int, dict], None] | None = None,
) -> SweepResult:
    """Run every case not yet done; write the table and plots; the result."""
    prepare(spec, out_dir, resume)
    done = finished(out_dir)
    keep = {sweep_case.OK} | (set() if retry_failed else {sweep_case.FAILED, sweep_case.TIMEOUT})
    todo = [c for c in spec.cases if done.get(c.id, {}).get("status") not in keep]
    timeout = timeout if timeout is not None else spec.timeout
    t0 = time.monotonic()
    done_now: set[str] = set()
    _end_cut_line(out_dir / RESULTS)
    with open(out_dir / RESULTS, "a") as results:

        def on_done(case: Case, row: dict) -> None:
            row = {"index": case.index, "params": case.params, **row}
            results.write(json.dumps(row) + "\n")
            results.flush()
            done[case.id] = row
            done_now.add(case.id)
            if progress is not None:
                progress(len(todo), len(done_now), row)

        if progress is not None:
            progress(len(todo), 0, {})
        if todo and ray_address:
            from ragno.experiment.sweep_ray import run_on_ray

            run_on_ray(ray_address, todo, timeout, workers, on_done, retries)
        elif todo:
            run_local(todo, timeout, workers or default_workers(), out_dir, on_done, retries)
    wall = time.monotonic() - t0
    rows = [sweep_table.flatten(done[c.id], spec.params) for c in spec.cases if c.id in done]
    files = sweep_table.write_tables(rows, out_dir)
    note = ""
    if sweep_plot.available():
        files += sweep_plot.plot_all(rows, spec.params, spec.plot, out_dir)
    else:
        note = "no plots: matplotlib is not installed (pip install 'ragno[sweep]')"
    result = SweepResult(out_dir, rows, len(done_now), wall, files, note)
    _summary(spec, result, ray_address, workers)
    return result


def _end_cut_line(path: Path) -> None:
    """A line cut short by a kill gets its newline, so the next row is a line of its own."""
    if path.is_file() and path.stat().st_size:
        with open(path, "rb+") as f:
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":
                f.write(b"\n")


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def run_local(
    cases: Iterable[Case],
    timeout,
    workers: int,
    out_dir: Path,
    on_done: Callable,
    retries: int = 0,
) -> None:
    """Each case on a pool thread that supervises its `ragno run`; Ctrl-C ends them all."""
    running = sweep_case.Running()
    pool = cf.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sweep")
    futures = {
        pool.submit(
            sweep_case.run_case_retrying, c.text, c.id, timeout, str(out_dir), running, retries
        ): c
        for c in cases
    }
    try:
        for f in cf.as_completed(futures):
            if not running.stopping:
                on_done(futures[f], f.result())
    except BaseException:
        running.stop_all()
        for f in futures:
            f.cancel()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _summary(spec: SweepSpec, r: SweepResult, ray_address: str | None, workers) -> None:
    s = {
        "name": spec.name,
        "cases": len(spec.cases),
        "ran_now": r.ran,
        "ok": r.count(sweep_case.OK),
        "failed": r.count(sweep_case.FAILED),
        "timeout": r.count(sweep_case.TIMEOUT),
        "wall_s": round(r.wall_s, 1),
        "backend": f"ray {ray_address}" if ray_address else "local",
        "workers": workers or (None if ray_address else default_workers()),
        "files": [str(p.relative_to(r.out_dir)) for p in r.files],
    }
    (r.out_dir / "summary.json").write_text(json.dumps(s, indent=1) + "\n")
