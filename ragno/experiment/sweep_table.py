"""The sweep's table: one row per case (parameters, status, metrics), as CSV and Parquet.

Parquet needs pyarrow (installed with rerun-sdk, a runtime dependency); without it the
table is written as JSON lines beside the CSV instead.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

# Metrics that are lists or nested in `ragno run`'s JSON, and how a table cell shows them.
_FLAT_POSE = {"x": "final_x_m", "y": "final_y_m", "yaw_deg": "final_yaw_deg"}
_SKIP = {"scenario"}  # the base's name, the same in every row
# The wall-clock figures: they depend on the machine and its load, not on the behaviour.
MACHINE_DEPENDENT = ("rtf", "wall_s", "host", "attempts")


def flatten(row: dict, params: list[str]) -> dict:
    """A result row (sweep_case.run_case plus its parameters) as one flat table row."""
    out = {"case": row["case"], "index": row.get("index")}
    for p in params:
        out[p] = row.get("params", {}).get(p)
    out.update(status=row["status"], error=row.get("error"), wall_s=row.get("wall_s"))
    out.update(host=row.get("host"), attempts=row.get("attempts"))
    for k, v in (row.get("metrics") or {}).items():
        if k in _SKIP:
            continue
        if k == "final_pose":
            out.update({_FLAT_POSE[a]: b for a, b in v.items() if a in _FLAT_POSE})
        elif k == "clamp_reasons":
            out["clamp_reasons"] = "; ".join(v)
        elif isinstance(v, list | dict):
            out[k] = json.dumps(v, sort_keys=True)
        else:
            out[k] = v
    return out


def columns(rows: list[dict]) -> list[str]:
    """Every column, in first-seen order (failed cases have no metric columns)."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    return cols


def write_tables(rows: list[dict], out_dir: Path) -> list[Path]:
    """results.csv and results.parquet (or results-table.jsonl without pyarrow)."""
    cols = columns(rows)
    csv_path = out_dir / "results.csv"
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({c: _cell(r.get(c)) for c in cols})
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        alt = out_dir / "results-table.jsonl"
        alt.write_text("".join(json.dumps({c: r.get(c) for c in cols}) + "\n" for r in rows))
        return [csv_path, alt]
    table = pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in rows])
    pq_path = out_dir / "results.parquet"
    pq.write_table(table, pq_path)
    return [csv_path, pq_path]


def _cell(v):
    return "" if v is None else v


def markdown(rows: list[dict], cols: list[str]) -> str:
    """The given columns of the rows as a Markdown table (docs, the summary)."""
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(_md(r.get(c)) for c in cols) + " |")
    return "\n".join(lines)


def _md(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def differences(a: list[dict], b: list[dict]) -> list[str]:
    """Where two sweeps' tables of the same cases differ, leaving out the wall-clock
    columns (MACHINE_DEPENDENT): empty for two lockstep runs of the same cases."""
    by_case = {r["case"]: r for r in b}
    out = []
    for ra in a:
        rb = by_case.get(ra["case"])
        if rb is None:
            out.append(f"case {ra['case']}: only in the first")
            continue
        for col in sorted(set(ra) | set(rb)):
            if col not in MACHINE_DEPENDENT and ra.get(col) != rb.get(col):
                out.append(f"case {ra['case']}: {col}: {ra.get(col)!r} != {rb.get(col)!r}")
    out += [f"case {c}: only in the second" for c in by_case.keys() - {r["case"] for r in a}]
    return out


def read_rows(out_dir: Path) -> list[dict]:
    """A finished sweep's table back from results.csv's sibling results.jsonl, flat."""
    meta = json.loads((out_dir / "sweep.json").read_text())
    rows = {}
    for line in (out_dir / "results.jsonl").read_text().splitlines():
        try:
            r = json.loads(line)
        except ValueError:
            continue
        rows[r["case"]] = r
    return [flatten(rows[c["case"]], meta["params"]) for c in meta["cases"] if c["case"] in rows]
