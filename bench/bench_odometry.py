"""Odometry drift against ground truth: legs alone, legs + gyro, fused with the camera.

Each case walks a ~5 m path with turns (square with turns in place, figure eight,
slalom) on flat or mildly rough ground (1.5 cm heightfield), tripod, on the stack with
the vision profile (sim camera 160x120 at 10 Hz, the vision service's visual odometry
and fusion) and a recorder; ragno.experiment.drift reads the MCAP file and compares
each estimate with truth/pose: the position error at the end as % of the distance
walked (the goal: fused <= 2 %), the largest error along the way, the final heading
error. `fused_vs_legs` is the fused end error over the legs-only one in the same run.
Lockstep by default; --realtime runs the sim paced (report the machine's load with it).

    ragno bench odometry [--json] [--realtime] [--paths square,slalom] [--grounds flat]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout

from ragno.experiment.drift import GROUNDS, PATHS, run_case  # noqa: E402

GOAL_PCT = 2.0
ESTIMATES = ("legs", "legs_gyro", "fused")


def _names(text: str, known) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in known]
    if bad:
        raise argparse.ArgumentTypeError(f"unknown {', '.join(bad)}; known: {', '.join(known)}")
    return names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--realtime", action="store_true", help="the sim paced in real time")
    ap.add_argument(
        "--paths",
        type=lambda s: _names(s, PATHS),
        default=list(PATHS),
        help=f"comma-separated, of {', '.join(PATHS)} (default all)",
    )
    ap.add_argument(
        "--grounds",
        type=lambda s: _names(s, GROUNDS),
        default=list(GROUNDS),
        help=f"comma-separated, of {', '.join(GROUNDS)} (default all)",
    )
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    cases = []
    with tempfile.TemporaryDirectory(prefix="ragno-bench-odometry-") as d:
        log_path = Path(d) / "services.log"
        with open(log_path, "w") as log:
            for ground in args.grounds:
                for path in args.paths:
                    print(f"odometry: {path} on {ground} ...", file=sys.stderr, flush=True)
                    try:
                        r = run_case(path, ground, realtime=args.realtime, log=log)
                    except Exception as exc:  # noqa: BLE001 - reported in the table, run goes on
                        log.flush()
                        r = {"path": path, "ground": ground, "error": str(exc)}
                        print(f"  failed: {exc}", file=sys.stderr)
                    else:
                        legs = r["legs"].get("end_error_m", 0.0)
                        fused = r["fused"].get("end_error_m")
                        if fused is not None and legs > 0:
                            r["fused_vs_legs"] = round(fused / legs, 3)
                        print(
                            "  "
                            + ", ".join(
                                f"{e} {r[e].get('end_error_pct', 'n/a')} %" for e in ESTIMATES
                            ),
                            file=sys.stderr,
                        )
                    cases.append(r)
    ok = [c for c in cases if "error" not in c and "end_error_pct" in c["fused"]]
    out = {
        "mode": "realtime" if args.realtime else "lockstep",
        "load_1min": round(os.getloadavg()[0], 2),
        "cases": cases,
        "goal_fused_le_2pct": bool(ok)
        and len(ok) == len(cases)
        and all(c["fused"]["end_error_pct"] <= GOAL_PCT for c in ok),
        "wall_s": round(time.monotonic() - t0, 1),
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"odometry drift, {out['mode']} (load {out['load_1min']}): end error % of distance")
    print("path      ground  dist m  legs %  legs+gyro %  fused %  fused max %  yaw deg l/lg/f")
    for c in cases:
        if "error" in c:
            print(f"{c['path']:<9} {c['ground']:<6}  failed: {c['error']}")
            continue
        le, lg, fu = (c[e] for e in ESTIMATES)
        print(
            f"{c['path']:<9} {c['ground']:<6} {lg.get('distance_m', 0):6.2f} "
            f"{le.get('end_error_pct', float('nan')):7.2f} "
            f"{lg.get('end_error_pct', float('nan')):12.2f} "
            f"{fu.get('end_error_pct', float('nan')):8.2f} "
            f"{fu.get('max_error_pct', float('nan')):12.2f}   "
            f"{le.get('end_yaw_error_deg', 0):.1f}/{lg.get('end_yaw_error_deg', 0):.1f}/"
            f"{fu.get('end_yaw_error_deg', 0):.1f}"
        )
    print(f"goal fused <= {GOAL_PCT} % on every case: {out['goal_fused_le_2pct']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
