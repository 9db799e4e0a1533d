"""Terrain cases on the stack: steps, block, stairs, holes, rough ground, slopes, the auto course.

    ragno bench terrain [--json] [--realtime] [--only NAME,...]

Each case is a scenario of scenarios/ run on the real stack (`ragno run`'s runner:
the sim, the gait and the reflex as processes over Zenoh), in lockstep by default or in
real time (`--realtime`). Printed for each: passed or not, the sim time, mean speed,
minimum stability margin, maximum tilt, gait changes and the final x. A case passes
when the robot did not fall, its margin stayed positive, its body never touched the
ground under it (when the run measures it) and it got at least to the case's `x` (a drop
deeper than the legs walk down: it stood before its edge, refusing it). The
auto course and the holes (gait auto) also run with their gait replaced by tripod and by
wave, for comparison (issue 12's rule for auto: farther than wave alone, its margin and
tilt no worse than tripod alone's).
Cases whose file is not in scenarios/ are skipped and said so. Progress on stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout

from ragno import REPO  # noqa: E402
from ragno.experiment.runner import run_scenario  # noqa: E402
from ragno.scenario import Gait, load_scenario  # noqa: E402

STEP_PAST = 0.20  # m past an edge: the rear feet (~0.17 m behind the origin) are past it
EDGE = 0.45  # m, where the climbing cases' edge is (their scenario files)
PROGRESS_LOG_S = 20.0  # s between progress lines when stderr is not a terminal

REFUSE_BEFORE = 0.05  # m: a refused drop's body origin stands this far before its edge
# (name, scenario file stem, x the body must reach — None: a drop deeper than the legs
# walk down, which the robot must refuse, standing REFUSE_BEFORE before it —, gait
# override or None)
CASES = [
    ("step up 0.03 m", "terrain-step-up-03", EDGE + STEP_PAST, None),
    ("step up 0.05 m", "terrain-step-up-05", EDGE + STEP_PAST, None),
    ("step up 0.06 m", "terrain-step-up-06", EDGE + STEP_PAST, None),
    ("step up 0.08 m", "terrain-step-up-08", EDGE + STEP_PAST, None),
    ("step up 0.10 m", "terrain-step-up-10", EDGE + STEP_PAST, None),
    ("step up 0.08 m, 20 deg", "terrain-step-up-08-angled", EDGE + STEP_PAST, None),
    ("step up 0.05 m, ripple", "terrain-step-up-05-ripple", EDGE + STEP_PAST, None),
    ("step down 0.03 m", "terrain-step-down-03", EDGE + STEP_PAST, None),
    ("step down 0.05 m", "terrain-step-down-05", EDGE + STEP_PAST, None),
    ("step down 0.06 m", "terrain-step-down-06", EDGE + STEP_PAST, None),
    ("step down 0.07 m", "terrain-step-down-07", EDGE + STEP_PAST, None),
    ("step down 0.08 m", "terrain-step-down-08", EDGE + STEP_PAST, None),
    ("step down 0.10 m (refused)", "terrain-step-down-10", None, None),
    ("block 0.08 m x 0.3 m", "terrain-block-08", 0.75 + STEP_PAST, None),
    ("block 0.05 m x 0.5 m", "terrain-block-05-deep", 0.95 + STEP_PAST, None),
    ("stairs 3 x 0.05 m", "terrain-stairs-05", 1.05 + STEP_PAST, None),
    ("holes (auto)", "terrain-holes", 0.75 + STEP_PAST, None),
    ("holes (tripod only)", "terrain-holes", 0.75 + STEP_PAST, "tripod"),
    ("holes (wave only)", "terrain-holes", 0.75 + STEP_PAST, "wave"),
    ("rough 0.03 m (wave)", "terrain-rough-03", 0.5, None),
    ("rough 0.05 m (wave)", "terrain-rough-05", 0.5, None),
    ("rough 0.07 m (wave)", "terrain-rough-07", 0.5, None),
    ("slope up 10 deg", "terrain-slope-up", 0.9, None),
    ("slope down 10 deg", "terrain-slope-down", 0.9, None),
    ("auto course (auto)", "terrain-auto-course", 1.0, None),
    ("auto course (tripod only)", "terrain-auto-course", 1.0, "tripod"),
    ("auto course (wave only)", "terrain-auto-course", 1.0, "wave"),
]


def _scenario(stem: str, gait: str | None):
    sc = load_scenario(REPO / "scenarios" / f"{stem}.yaml")
    if gait is not None:
        # the same course with one gait; cycle periods of the original gait do not carry
        params = {
            k: v for k, v in sc.gait.params.items() if k not in ("cycle_period", "duty_factor")
        }
        sc = dataclasses.replace(sc, gait=Gait(gait, params), name=f"{sc.name}-{gait}")
    return sc


def _passed(m: dict, x_min: float | None) -> tuple[bool, str]:
    why = []
    if m.get("fell"):
        why.append("fell")
    margin = m.get("min_stability_margin_m")
    if margin is None or margin <= 0:
        why.append("margin <= 0")
    clearance = m.get("min_body_clearance_m")
    if clearance is not None and clearance <= 0:
        why.append("body touched")
    x = m["final_pose"]["x"]
    if x_min is None and x > EDGE - REFUSE_BEFORE:
        why.append(f"not refused: x {x:.2f} > {EDGE - REFUSE_BEFORE:.2f} m")
    elif x_min is not None and x < x_min:
        why.append(f"x {x:.2f} < {x_min:.2f} m")
    return not why, "; ".join(why)


def _progress(name: str):
    last = [0.0]
    # on a terminal one line rewritten in place; in a log a line every PROGRESS_LOG_S
    tty = sys.stderr.isatty()
    every, start, end = (2.0, "\r", "") if tty else (PROGRESS_LOG_S, "", "\n")

    def report(sim_t: float, duration: float) -> None:
        now = time.monotonic()
        if now - last[0] >= every:
            last[0] = now
            # before the sim's first clock there is no sim time yet
            at = f"{sim_t:5.1f}" if math.isfinite(sim_t) else "start"
            print(f"{start}  {name}: {at} / {duration:.0f} s sim", end=end, file=sys.stderr)

    return report


def run_case(
    name: str, stem: str, x_min: float | None, gait: str | None, realtime: bool, log
) -> dict:
    sc = _scenario(stem, gait)
    t0 = time.monotonic()
    m = run_scenario(sc, lockstep=not realtime, log=log, progress=_progress(name))
    ok, why = _passed(m, x_min)
    print(
        f"{chr(13) if sys.stderr.isatty() else ''}  {name}: "
        f"{'passed' if ok else 'FAILED ' + why} ({time.monotonic() - t0:.0f} s wall)",
        file=sys.stderr,
    )
    return {
        "case": name,
        "scenario": sc.name,
        "passed": ok,
        "why": why,
        "time_s": m["duration_s"],
        "mean_speed_mps": m["mean_speed_mps"],
        "min_margin_m": m["min_stability_margin_m"],
        "max_tilt_deg": m["max_tilt_deg"],
        "min_body_clearance_m": m.get("min_body_clearance_m"),
        "gait_changes": m["gait_switches"],
        "final_gait": m.get("final_gait"),
        "final_x_m": m["final_pose"]["x"],
        "final_yaw_deg": m["final_pose"]["yaw_deg"],
        "fell": m["fell"],
        "rtf": m.get("rtf"),
    }


def _mm(v: float | None) -> str:
    return "-" if v is None else f"{1000 * v:.1f}"


def _table(rows: list[dict], mode: str) -> str:
    out = [
        f"terrain cases ({mode})",
        f"  {'case':28} {'result':7} {'time s':>6} {'speed m/s':>9} {'margin mm':>9} "
        f"{'tilt deg':>8} {'clear mm':>8} {'changes':>7} {'x m':>5}",
    ]
    for r in rows:
        if "skipped" in r:
            out.append(f"  {r['case']:28} skipped ({r['skipped']})")
            continue
        out.append(
            f"  {r['case']:28} {'passed' if r['passed'] else 'FAILED':7} {r['time_s']:6.1f} "
            f"{r['mean_speed_mps']:9.3f} {_mm(r['min_margin_m']):>9} {r['max_tilt_deg']:8.1f} "
            f"{_mm(r['min_body_clearance_m']):>8} "
            f"{r['gait_changes']:7d} {r['final_x_m']:5.2f}"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ragno bench terrain", description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--realtime", action="store_true", help="real time instead of lockstep")
    ap.add_argument("--only", default="", help="comma-separated scenario stems to run")
    args = ap.parse_args(argv)
    only = {s.strip() for s in args.only.split(",") if s.strip()}
    known = {stem for _, stem, _, _ in CASES}
    if only - known:
        ap.error(
            f"unknown case(s) {', '.join(sorted(only - known))}; known: {', '.join(sorted(known))}"
        )
    mode = "real time" if args.realtime else "lockstep"
    rows = []
    with tempfile.TemporaryDirectory() as d, open(Path(d) / "services.log", "w") as log:
        for name, stem, x_min, gait in CASES:
            if only and stem not in only:
                continue
            if not (REPO / "scenarios" / f"{stem}.yaml").is_file():
                rows.append({"case": name, "scenario": stem, "skipped": "no scenario file"})
                print(f"  {name}: skipped (no scenarios/{stem}.yaml)", file=sys.stderr)
                continue
            rows.append(run_case(name, stem, x_min, gait, args.realtime, log))
    ran = [r for r in rows if "skipped" not in r]
    out = {
        "bench": "terrain",
        "mode": mode,
        "cases": rows,
        "passed": sum(r["passed"] for r in ran),
        "ran": len(ran),
    }
    print(json.dumps(out) if args.json else _table(rows, mode))
    return 0


if __name__ == "__main__":
    sys.exit(main())
