"""Record every scenario's lockstep metrics, or check them against a record, bit for bit.

A refactor must not change behaviour: a lockstep run is deterministic, so its metrics
JSON (all but the machine-dependent `rtf`) is the same before and after. Run

    .venv/bin/python tools/same_behaviour.py record before.json     # on the old code
    .venv/bin/python tools/same_behaviour.py compare before.json    # on the new code

`record` runs every scenario twice. A scenario whose two runs differ is not deterministic
as it stands (a service outside the lockstep contract, docs/lockstep.md): `compare` names
it and the fields that vary, and checks it for the fields that held. Every other scenario
must match bit for bit; `compare` prints each difference and exits 1 if there is any.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
# Wall-clock figures: they depend on the machine, not on the behaviour.
MACHINE_DEPENDENT = {"rtf"}


def scenario_files(names: list[str]) -> list[Path]:
    files = sorted((REPO / "scenarios").glob("*.yaml"))
    return [f for f in files if not names or f.stem in names]


def run_one(path: Path) -> dict:
    ragno = Path(sys.executable).with_name("ragno")
    proc = subprocess.run(
        [str(ragno), "run", str(path), "--lockstep", "--json"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    if proc.returncode != 0:
        return {"error": f"exit {proc.returncode}: {proc.stderr.strip()[-400:]}"}
    m = json.loads(proc.stdout.strip().splitlines()[-1])
    return {k: v for k, v in m.items() if k not in MACHINE_DEPENDENT}


def record(out: Path, names: list[str], runs: int = 2) -> int:
    results = {}
    files = scenario_files(names)
    for i, f in enumerate(files, 1):
        t0 = time.monotonic()
        results[f.stem] = {"runs": [run_one(f) for _ in range(runs)]}
        print(
            f"[{i}/{len(files)}] {f.stem}: {time.monotonic() - t0:.0f} s",
            file=sys.stderr,
            flush=True,
        )
    out.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    print(f"wrote {out} ({len(results)} scenarios)")
    return 0


def diff(a, b, path=""):
    if isinstance(a, dict) and isinstance(b, dict):
        # a metric added since the record (in b only) is a new figure, not a new behaviour
        for k in sorted(a if path == "" else set(a) | set(b)):
            yield from diff(a.get(k), b.get(k), f"{path}.{k}" if path else k)
    elif a != b:
        yield f"{path}: {a!r} -> {b!r}"


def compare(ref: Path, names: list[str]) -> int:
    before = json.loads(ref.read_text())
    bad = 0
    for f in scenario_files(names):
        if f.stem not in before:
            print(f"{f.stem}: not in {ref}, skipped")
            continue
        first, *others = before[f.stem]["runs"]
        varying = {c.split(":")[0] for o in others for c in diff(first, o)}
        now = run_one(f)
        changes = [c for c in diff(first, now) if c.split(":")[0] not in varying]
        verdict = "same" if not changes else "DIFFERS"
        if varying:
            verdict += f" (varies run to run before the change: {', '.join(sorted(varying))})"
        print(f"{f.stem}: {verdict}", flush=True)
        for c in changes:
            print(f"   {c}")
        bad += bool(changes)
    print(f"{bad} scenario(s) differ")
    return 1 if bad else 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("action", choices=["record", "compare"])
    p.add_argument("file", type=Path, help="the metrics record (JSON)")
    p.add_argument("scenarios", nargs="*", help="scenario names (default: all)")
    a = p.parse_args()
    return record(a.file, a.scenarios) if a.action == "record" else compare(a.file, a.scenarios)


if __name__ == "__main__":
    sys.exit(main())
