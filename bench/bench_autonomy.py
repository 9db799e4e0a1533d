"""Autonomy: reach a goal 3-4 m away through a seeded random field of boxes, on the real stack.

Each field: boxes of different sizes, heights and yaws near the straight line from the
start to the goal, some of them low enough to walk over (`CLIMBABLE_M`); a field is kept
only if the true geometry has a free way (A* on the true map, inflated by the planner's
clearance: ragno.nav), whose length is the reference for the path walked. Each field
runs as `ragno run --profile vision` (sim with its camera, vision, the map, the planner,
gait, reflex) in lockstep, or in real time with `--realtime`; the planner follows the
gait's odometry corrected by vision's fused pose (or, `--pose-source odometry`, the
odometry alone),
the figures come from the sim's ground truth:

  success      the robot (truth) ends within 0.10 m of the goal
  touches      fields where the footprint's clearance to a box it cannot climb was <= 0
  failures     by cause: "odometry" (the planner stopped where its pose - fused or the
               odometry - put the goal, more than 0.10 m from the true goal), other
               (blocked, out of time)
  time         sim time to the goal
  path ratio   distance walked / the shortest free path (truth, same clearance)
  odometry     |odometry - truth| at the end; fused: |vision's fused pose - truth|

Progress on stderr; `--json` prints one object. The reference in the same run is the
shortest free path on the true map (the ratio above).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import random
import re
import statistics
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout

import numpy as np  # noqa: E402

from ragno.nav.grid import OccupancyGrid  # noqa: E402
from ragno.nav.route import length, plan_route  # noqa: E402
from ragno.nav.search import SearchParams, inflation  # noqa: E402
from ragno.robot.plane import robot_half_width, robot_reach_radius  # noqa: E402

CLEARANCE_M = 0.08  # the planner's default clearance_m
CORNER_CLEARANCE_M = 0.03  # and its corner_clearance_m
CLIMBABLE_M = 0.02  # height of the low boxes (the planner walks over <= 0.03 m)
GOAL_RANGE_M = (3.0, 4.0)
BOXES = (3, 6)  # boxes per field
KEEP_OFF_M = 0.55  # no box this near the start or the goal
DURATION_PER_M = 22.0  # sim s of run per metre to the goal (then it counts as failed)
MAX_TRIES = 200  # fields drawn to find one with a free way
# A failed field ending this near where its odometry error would put the goal is the
# odometry's failure (the planner stopped at the goal it believed in).
ODOMETRY_SLACK_M = 0.05
# A stack that does not come up (a service not healthy in time on a loaded host) is no
# run of the field: it is tried again, and the attempts are reported.
STACK_RETRIES = 2


def _box(rng: random.Random, gx: float, gy: float) -> dict:
    d = math.hypot(gx, gy)
    ux, uy = gx / d, gy / d
    s = rng.uniform(0.7, d - 0.6)
    lat = rng.uniform(-0.5, 0.5)
    low = rng.random() < 0.25
    sx = rng.uniform(0.04, 0.06) if low else rng.uniform(0.08, 0.4)
    sy = rng.uniform(0.3, 0.6) if low else rng.uniform(0.08, 0.4)
    return {
        "kind": "box",
        "x": round(s * ux - lat * uy, 3),
        "y": round(s * uy + lat * ux, 3),
        "size_x": round(sx, 3),
        "size_y": round(sy, 3),
        "height": CLIMBABLE_M if low else round(rng.uniform(0.08, 0.2), 3),
        "yaw_deg": round(rng.uniform(0.0, 180.0), 1),
    }


def _corners(b: dict) -> list[tuple[float, float]]:
    c, s = math.cos(math.radians(b["yaw_deg"])), math.sin(math.radians(b["yaw_deg"]))
    hx, hy = b["size_x"] / 2, b["size_y"] / 2
    pts = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
    return [(b["x"] + c * u - s * v, b["y"] + s * u + c * v) for u, v in pts]


def true_route(boxes: list[dict], goal: tuple[float, float]):
    """The shortest free route on the true map (the planner's grid, clearance and climbing
    height), or None when there is no way."""
    grid = OccupancyGrid.around([(0.0, 0.0), goal])
    res = grid.p.resolution
    xs = grid.origin[0] + (np.arange(grid.width) + 0.5) * res
    ys = grid.origin[1] + (np.arange(grid.height) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    for b in boxes:
        c, s = math.cos(math.radians(b["yaw_deg"])), math.sin(math.radians(b["yaw_deg"]))
        u = (gx - b["x"]) * c + (gy - b["y"]) * s
        v = -(gx - b["x"]) * s + (gy - b["y"]) * c
        # A cell is the box's if any part of it is: the box grown by half a cell.
        inside = (np.abs(u) <= b["size_x"] / 2 + res / 2) & (np.abs(v) <= b["size_y"] / 2 + res / 2)
        grid.logodds[inside] = grid.p.l_max
        grid.tallest[inside] = np.maximum(grid.tallest[inside], b["height"])
    half = robot_half_width()
    grow = inflation(half, CLEARANCE_M, robot_reach_radius(), CORNER_CLEARANCE_M)
    p = SearchParams(inflation=grow, footprint=half, escape=0.0)
    route = plan_route(grid, 0.03, (0.0, 0.0), [(goal[0], goal[1], 0.0)], p)
    return None if route.blocked else route


def make_field(seed: int) -> dict:
    """A field with a free way: boxes, goal, the shortest free path's length."""
    rng = random.Random(seed)
    for _ in range(MAX_TRIES):
        d = rng.uniform(*GOAL_RANGE_M)
        heading = math.radians(rng.uniform(-30.0, 30.0))
        goal = (round(d * math.cos(heading), 3), round(d * math.sin(heading), 3))
        boxes = []
        for _ in range(rng.randint(*BOXES)):
            b = _box(rng, *goal)
            far = all(
                min(math.dist(c, q) for c in _corners(b)) > KEEP_OFF_M for q in ((0, 0), goal)
            )
            if far:
                boxes.append(b)
        route = true_route(boxes, goal)
        if boxes and route is not None:
            return {"seed": seed, "goal": goal, "boxes": boxes, "shortest_m": length((0, 0), route)}
    raise RuntimeError(f"seed {seed}: no field with a free way in {MAX_TRIES} tries")


def scenario_text(field: dict) -> str:
    import yaml

    d = math.hypot(*field["goal"])
    doc = {
        "name": f"autonomy-{field['seed']}",
        "description": "bench_autonomy: a seeded random field of boxes",
        "terrain": {"kind": "flat"},
        "start": {"x": 0.0, "y": 0.0, "yaw_deg": 0.0},
        "gait": {"type": "tripod", "step_height": 0.03, "cycle_period": 1.0},
        "obstacles": field["boxes"],
        "path": [{"x": field["goal"][0], "y": field["goal"][1]}],
        "duration": round(DURATION_PER_M * d, 1),
    }
    return yaml.safe_dump(doc, sort_keys=False)


def run_field(field: dict, lockstep: bool, tmp: Path, pose_source: str = "fused") -> dict:
    from ragno.experiment.runner import run_scenario
    from ragno.scenario import load_scenario

    path = tmp / f"field-{field['seed']}.yaml"
    path.write_text(scenario_text(field))
    sc = load_scenario(path)
    t0 = time.monotonic()
    load = os.getloadavg()[0]
    errors = []
    for _ in range(1 + STACK_RETRIES):
        with open(tmp / f"field-{field['seed']}.log", "w") as log:
            try:
                m = run_scenario(sc, lockstep=lockstep, profiles=["vision"], log=log)
                break
            except Exception as exc:  # noqa: BLE001 - a stack that fails is a failed field
                errors.append(str(exc))
    else:
        return {"seed": field["seed"], "error": errors[-1], "success": False, "failure": "error"}
    touches = [
        o["min_clearance_m"]
        for o, b in zip(m.get("obstacles", []), field["boxes"], strict=True)
        if b["height"] > CLIMBABLE_M
    ]
    success = bool(m.get("goal_reached"))
    return {
        "seed": field["seed"],
        "success": success,
        "failure": None if success else _failure(m, pose_source),
        "touched": any(c <= 0.0 for c in touches),
        "min_clearance_m": min(touches) if touches else None,
        "time_to_goal_s": m.get("time_to_goal_s"),
        "distance_m": m["distance_m"],
        "shortest_m": round(field["shortest_m"], 3),
        "path_ratio": round(m["distance_m"] / field["shortest_m"], 3),
        "odometry_error_m": m.get("odometry_error_m"),
        "fused_error_m": m.get("fused_error_m"),
        "goal_distance_m": m.get("goal_distance_m"),
        "rtf": m.get("rtf"),
        "wall_s": round(time.monotonic() - t0, 1),
        "load_1min": round(load, 1),  # at the field's start
        **_gait_ticks((tmp / f"field-{field['seed']}.log").read_text()),
        "stack_errors": errors,  # attempts whose stack did not come up (retried)
    }


_GAIT_EXIT = re.compile(r"gait: stopped after (\d+) ticks \(\d+ gait switches, (\d+) robot ticks")


def _gait_ticks(log: str) -> dict:
    """The gait's ticks and the robot ticks it skipped (real time: they got no command of
    their own), from its exit line in the services' log."""
    got = _GAIT_EXIT.findall(log)
    if not got:
        return {"gait_ticks": None, "robot_ticks_skipped": None}
    ticks, skipped = (int(v) for v in got[-1])
    return {
        "gait_ticks": ticks,
        "robot_ticks_skipped": skipped,
        "skipped_share": round(skipped / max(1, ticks + skipped), 3),
    }


def _failure(m: dict, pose_source: str = "fused") -> str:
    """Why a field failed: the planner stopped where its pose put the goal, or not."""
    gd, oe = m.get("goal_distance_m"), m.get("odometry_error_m")
    if pose_source == "fused" and m.get("fused_error_m") is not None:
        oe = m["fused_error_m"]
    if gd is not None and oe is not None and gd <= oe + ODOMETRY_SLACK_M:
        return "odometry"  # the planner thought it was there
    return "short"  # stopped elsewhere: blocked, or out of time


def _median(xs):
    xs = [x for x in xs if x is not None]
    return round(statistics.median(xs), 3) if xs else None


def summary(results: list[dict], lockstep: bool) -> dict:
    ok = [r for r in results if r["success"]]
    n = len(results)
    rate = len(ok) / n if n else 0.0
    touches = sum(1 for r in results if r.get("touched"))
    goal = 0.95 if lockstep else 0.90
    return {
        "mode": "lockstep" if lockstep else "realtime",
        "fields": n,
        "success_rate": round(rate, 3),
        "touches": touches,
        "failures_odometry": sum(1 for r in results if r.get("failure") == "odometry"),
        "failures_other": sum(1 for r in results if r.get("failure") not in (None, "odometry")),
        "time_to_goal_s_median": _median(r["time_to_goal_s"] for r in ok),
        "path_ratio_median": _median(r["path_ratio"] for r in ok),
        "path_ratio_max": max((r["path_ratio"] for r in ok), default=None),
        "odometry_error_m_median": _median(r.get("odometry_error_m") for r in results),
        "fused_error_m_median": _median(r.get("fused_error_m") for r in results),
        "fused_error_m_max": max(
            (r["fused_error_m"] for r in results if r.get("fused_error_m") is not None),
            default=None,
        ),
        "odometry_error_m_max": max(
            (r["odometry_error_m"] for r in results if r.get("odometry_error_m") is not None),
            default=None,
        ),
        "rtf_median": _median(r.get("rtf") for r in results),
        "skipped_share_median": _median(r.get("skipped_share") for r in results),
        "load_1min_range": [
            min((r.get("load_1min", 0.0) for r in results), default=None),
            max((r.get("load_1min", 0.0) for r in results), default=None),
        ],
        "goal_success": goal,
        "goal_met": rate >= goal and (touches == 0 or not lockstep),
        "runs": results,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ragno bench autonomy", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--realtime", action="store_true", help="real time (default: lockstep)")
    ap.add_argument("--fields", type=int, default=20, help="obstacle fields (default 20)")
    ap.add_argument("--seed", type=int, default=1, help="first field's seed (default 1)")
    ap.add_argument(
        "--jobs", type=int, default=1, help="fields run at once, each its own stack (default 1)"
    )
    ap.add_argument("--keep", metavar="DIR", help="keep each field's scenario and service log here")
    ap.add_argument(
        "--pose-source",
        choices=("odometry", "fused"),
        default="fused",
        help="the pose the planner follows (default: fused, the planner's default)",
    )
    args = ap.parse_args(argv)
    if args.fields < 1 or args.jobs < 1:
        ap.error("--fields and --jobs must be at least 1")
    os.environ["RAGNO_PLANNER_POSE_SOURCE"] = args.pose_source  # the stacks inherit it
    lockstep = not args.realtime
    fields = [make_field(args.seed + k) for k in range(args.fields)]
    done: list[dict] = []
    keep = Path(args.keep) if args.keep else None
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
    with (
        contextlib.nullcontext(str(keep))
        if keep
        else tempfile.TemporaryDirectory(prefix="ragno-bench-autonomy-")
    ) as d:

        def one(field):
            r = run_field(field, lockstep, Path(d), args.pose_source)
            done.append(r)
            print(
                f"[{len(done)}/{len(fields)}] seed {r['seed']}: "
                + ("reached" if r["success"] else "NOT reached")
                + (f", {r['time_to_goal_s']} s" if r.get("time_to_goal_s") else "")
                + (", TOUCHED" if r.get("touched") else "")
                + (f", path x{r['path_ratio']}" if "path_ratio" in r else "")
                + (f", odometry off {r['odometry_error_m']} m" if r.get("odometry_error_m") else "")
                + (f", fused off {r['fused_error_m']} m" if r.get("fused_error_m") else "")
                + (f" (failure: {r['failure']})" if r.get("failure") else "")
                + (f" ({r['error']})" if "error" in r else ""),
                file=sys.stderr,
                flush=True,
            )
            return r

        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            results = list(pool.map(one, fields))
    out = summary(results, lockstep)
    out["pose_source"] = args.pose_source
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"autonomy ({out['mode']}, {out['fields']} fields, seeds {args.seed}.., "
            f"pose {args.pose_source})"
        )
        for k in (
            "success_rate",
            "touches",
            "failures_odometry",
            "failures_other",
            "time_to_goal_s_median",
            "path_ratio_median",
            "path_ratio_max",
            "odometry_error_m_median",
            "odometry_error_m_max",
            "fused_error_m_median",
            "fused_error_m_max",
            "rtf_median",
        ):
            print(f"  {k:26s} {out[k]}")
        print(f"  goal (>= {out['goal_success']:.0%}, no touch in lockstep): {out['goal_met']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
