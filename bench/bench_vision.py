"""Vision's accuracy against ground truth: obstacle distance and bearing, misses, false positives.

Accuracy: one box at a time (sides 0.1-0.3 m, yaw 0 or 30 deg, 0.4-1.5 m ahead, bearing
0 or +-12 deg) in front of the standing MuJoCo robot; the sim's camera (160x120, JPEG 80,
as `ragno run --profile vision`) renders the frame and the vision service's detection
(services/vision/detect.py, default settings) finds it. Truth: the box's nearest point to
the body origin (the camera sees its bottom front edge) and the bearing of the middle of
its visible extent. A box with no detection within its bearing span (+-5 deg) is a miss;
a detection elsewhere is a false positive. Goal: distance error <= 5 %.

False positives: walks on empty ground on the stack (vision profile, recorder), any
obstacle in vision/obstacles is false; counted per minute of sim time: a 2-minute walk
with turns on flat ground (goal: none), a 10 deg slope walked up and one walked down with
the body leveling, the slope walked with turns (up, across, down), mildly rough ground.
Lockstep by default; --realtime paces the sim (report the load).

    ragno bench vision [--json] [--realtime] [--walk-s 120] [--no-walks]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout
os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

WIDTH, HEIGHT, JPEG_QUALITY = 160, 120, 80
DISTANCES = (0.4, 0.6, 0.8, 1.0, 1.25, 1.5)
BEARINGS_DEG = (0.0, 12.0, -12.0)
BOXES = ((0.1, 0.3), (0.2, 0.2), (0.3, 0.1))  # size_x, size_y (m)
YAWS_DEG = (0.0, 30.0)
BOX_HEIGHT = 0.15
SETTLE_TICKS = 25  # the standing robot settles before the frame
BEARING_SLACK_DEG = 5.0
GOAL_DISTANCE_PCT = 5.0


def _scenario(box: dict | None, terrain: str = "{kind: flat}") -> str:
    obs = ""
    if box:
        obs = (
            "obstacles:\n  - {kind: box, " + ", ".join(f"{k}: {v}" for k, v in box.items()) + "}\n"
        )
    return f"name: vision-case\nterrain: {terrain}\n{obs}duration: 10\n"


def _truth(box: dict, cam_fov_half: float) -> tuple[float, float, float, float]:
    """(distance, bearing, bearing span low, high) of the box from the body origin."""
    from ragno.scenario import parse_scenario

    ob = parse_scenario(_scenario(box)).obstacles[0]
    corners = np.array(ob.corners())
    edge = np.concatenate(
        [np.linspace(corners[i], corners[(i + 1) % 4], 200) for i in range(4)], axis=0
    )
    dist = float(np.min(np.hypot(edge[:, 0], edge[:, 1])))
    brg = np.arctan2(edge[:, 1], edge[:, 0])
    lo, hi = max(float(brg.min()), -cam_fov_half), min(float(brg.max()), cam_fov_half)
    return dist, 0.5 * (lo + hi), lo, hi


def _frame(box: dict | None):
    """The standing robot's camera frame with `box` in the world (BGR, decoded JPEG)."""
    import mujoco

    from ragno.scenario import parse_scenario
    from ragno.twin.engine import SimEngine

    e = SimEngine(parse_scenario(_scenario(box)))
    for _ in range(SETTLE_TICKS):
        e.step()
    r = mujoco.Renderer(e.m, height=HEIGHT, width=WIDTH)
    try:
        mujoco.mj_camlight(e.m, e.d)
        r.update_scene(e.d, camera="front")
        rgb = r.render()
    finally:
        r.close()
    ok, jpg = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    return cv2.imdecode(jpg, cv2.IMREAD_COLOR), e.body_pose()


def accuracy(progress=None) -> dict:
    """Every box case: detected distance and bearing against truth, misses, false ones."""
    from ragno.services.vision.detect import DetectParams, detect
    from ragno.services.vision.frames import camera_model

    cam = camera_model(WIDTH, HEIGHT)
    fov_half = math.atan(math.tan(math.radians(cam.fovy_deg) / 2) * WIDTH / HEIGHT)
    cases, n = [], len(DISTANCES) * len(BEARINGS_DEG) * len(BOXES) * len(YAWS_DEG)
    for d in DISTANCES:
        for b in BEARINGS_DEG:
            for sx, sy in BOXES:
                for yaw in YAWS_DEG:
                    if progress:
                        progress(len(cases), n)
                    # the box's centre: its near face `d` ahead along the bearing
                    reach = d + sx / 2
                    box = {
                        "x": round(reach * math.cos(math.radians(b)), 4),
                        "y": round(reach * math.sin(math.radians(b)), 4),
                        "size_x": sx,
                        "size_y": sy,
                        "height": BOX_HEIGHT,
                        "yaw_deg": yaw,
                    }
                    case = _case(box, cam, fov_half, detect, DetectParams())
                    cases.append({"nominal_m": d, **case})
    return _summary(cases)


def _case(box, cam, fov_half, detect, params) -> dict:
    img, _pose = _frame(box)
    found, _, _ = detect(img, cam, params)
    dist, brg, lo, hi = _truth(box, fov_half)
    slack = math.radians(BEARING_SLACK_DEG)
    hits = [f for f in found if lo - slack <= f.bearing <= hi + slack]
    out = {
        "box": box,
        "true_distance_m": round(dist, 4),
        "true_bearing_deg": round(math.degrees(brg), 2),
        "detected": bool(hits),
        "false_positives": len(found) - len(hits),
    }
    if hits:
        h = min(hits, key=lambda f: f.distance)
        out["distance_m"] = round(h.distance, 4)
        out["distance_error_pct"] = round(100 * (h.distance - dist) / dist, 2)
        out["bearing_error_deg"] = round(math.degrees(h.bearing - brg), 2)
    return out


def _summary(cases: list[dict]) -> dict:
    hit = [c for c in cases if c["detected"]]
    by_d: dict = {}
    for c in hit:
        key = f"{c['nominal_m']:.2f}"
        by_d.setdefault(key, []).append(c)
    rows = {}
    for d, cs in sorted(by_d.items(), key=lambda kv: float(kv[0])):
        e = np.abs([c["distance_error_pct"] for c in cs])
        rows[d] = {
            "cases": len(cs),
            "mean_abs_distance_error_pct": round(float(e.mean()), 2),
            "max_abs_distance_error_pct": round(float(e.max()), 2),
            "max_abs_bearing_error_deg": round(
                float(np.max(np.abs([c["bearing_error_deg"] for c in cs]))), 2
            ),
        }
    errs = np.abs([c["distance_error_pct"] for c in hit]) if hit else np.array([np.inf])
    return {
        "cases": len(cases),
        "misses": len(cases) - len(hit),
        "false_positives": int(sum(c["false_positives"] for c in cases)),
        "max_abs_distance_error_pct": round(float(errs.max()), 2),
        "mean_abs_distance_error_pct": round(float(errs.mean()), 2),
        "max_abs_bearing_error_deg": round(
            float(max((abs(c["bearing_error_deg"]) for c in hit), default=math.inf)), 2
        ),
        "by_distance": rows,
        "worst": sorted(hit, key=lambda c: -abs(c["distance_error_pct"]))[:3],
        "missed": [c["box"] for c in cases if not c["detected"]][:5],
    }


# ------------------------------------------------------------------ false positives (stack)
WALKS = {
    # name: (terrain, gait section, timeline builder)
    "flat_turns": ("{kind: flat}", "{type: tripod}"),
    "slope_leveling": ("{kind: slope, angle_deg: 10, axis: x}", "{type: tripod, leveling: true}"),
    "slope_down_leveling": (
        "{kind: slope, angle_deg: -10, axis: x}",
        "{type: tripod, leveling: true}",
    ),
    # straight 4 s, a turn of 3 s, ...: up, across and down the slope in turn
    "slope_turns": ("{kind: slope, angle_deg: 10, axis: x}", "{type: tripod, leveling: true}"),
    "rough": (
        "{kind: rough, amplitude: 0.015, seed: 5, scale: 0.1, extent: 10.0, clear_radius: 0.25}",
        "{type: tripod}",
    ),
}


def _walk_text(name: str, seconds: float) -> str:
    terrain, gait = WALKS[name]
    lines, t, k = [], 0.5, 0
    while t < seconds - 0.5:
        if name in ("slope_leveling", "slope_down_leveling"):  # straight up (down) the slope
            lines.append(f"  - {{t: {t:.2f}, velocity: {{vx: 0.10, wz: 0.0}}}}")
            break
        # straight 4 s, then a turn in place of 3 s, alternately left and right
        lines.append(f"  - {{t: {t:.2f}, velocity: {{vx: 0.15, wz: 0.0}}}}")
        if t + 4 < seconds:  # a walk's end may cut the turn (events after it are refused)
            # on the slope always left: up, across, down, across, ... (~103 deg a turn)
            wz = 0.6 if k % 2 or name == "slope_turns" else -0.6
            lines.append(f"  - {{t: {t + 4:.2f}, velocity: {{vx: 0.0, wz: {wz}}}}}")
        t, k = t + 7.0, k + 1
    return (
        f"name: vision-fp-{name}\nterrain: {terrain}\ngait: {gait}\ntimeline:\n"
        + "\n".join(lines)
        + f"\nduration: {seconds:.1f}\n"
    )


def false_positives(name: str, seconds: float, realtime: bool, log) -> dict:
    from ragno.experiment.runner import run_scenario
    from ragno.record.mcap_io import McapScan
    from ragno.scenario import load_scenario

    with tempfile.TemporaryDirectory(prefix="ragno-bench-vision-") as d:
        sc_path = Path(d) / f"vision-fp-{name}.yaml"
        sc_path.write_text(_walk_text(name, seconds))
        mcap = Path(d) / "run.mcap"
        rec = ["ragno", "record", "--out", str(mcap), "--no-derived", "--keys", "vision/obstacles"]
        m = run_scenario(
            load_scenario(sc_path),
            lockstep=not realtime,
            profiles=["vision"],
            log=log,
            extra_services={"recorder": rec},
        )
        frames, false, stamps = 0, 0, []
        for rm in McapScan(mcap).messages():
            msg = rm.decode()
            frames += 1
            if len(msg.obstacles):
                false += 1
                stamps.append(msg.header.stamp.ToNanoseconds() * 1e-9)
    minutes = m["duration_s"] / 60.0
    # consecutive frames (<= 0.3 s apart) with obstacles are one false sighting
    events = sum(1 for i, t in enumerate(stamps) if i == 0 or t - stamps[i - 1] > 0.3)
    return {
        "walk": name,
        "sim_s": m["duration_s"],
        "distance_m": m["distance_m"],
        "frames": frames,
        "frames_with_obstacles": false,
        "false_sightings": events,
        "false_per_minute": round(events / max(minutes, 1e-9), 2),
        "first_at_s": round(stamps[0], 2) if stamps else None,
        "max_tilt_deg": m["max_tilt_deg"],
        "rtf": m["rtf"],
    }


def _walk_or_failure(name: str, seconds: float, realtime: bool, log) -> dict:
    """The walk's figures, or what stopped it (a run that did not finish in time on a loaded
    host): one walk's failure is reported and the others still run."""
    try:
        return false_positives(name, seconds, realtime, log)
    except RuntimeError as exc:
        print(f"vision: {name} walk failed: {exc}", file=sys.stderr, flush=True)
        return {"walk": name, "error": str(exc)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--realtime", action="store_true", help="the walks' sim paced in real time")
    ap.add_argument("--walk-s", type=float, default=120.0, help="sim s of the flat walk (120)")
    ap.add_argument("--no-walks", action="store_true", help="accuracy only (no stack runs)")
    ap.add_argument("--no-accuracy", action="store_true", help="the walks only")
    ap.add_argument(
        "--walks",
        default=",".join(WALKS),
        help=f"comma-separated, of {', '.join(WALKS)} (default all)",
    )
    args = ap.parse_args(argv)
    if args.walk_s <= 5:
        ap.error("--walk-s must be more than 5 s")
    walk_names = [w.strip() for w in args.walks.split(",") if w.strip()]
    unknown = [w for w in walk_names if w not in WALKS]
    if unknown:
        ap.error(f"unknown walk {', '.join(unknown)}; known: {', '.join(WALKS)}")
    t0 = time.monotonic()
    out: dict = {"mode": "realtime" if args.realtime else "lockstep"}

    def progress(i, n):
        if i % 12 == 0:
            print(f"vision: accuracy case {i + 1}/{n}", file=sys.stderr, flush=True)

    if not args.no_accuracy:
        out["accuracy"] = accuracy(progress)
    if not args.no_walks:
        walks = []
        with tempfile.TemporaryDirectory() as d, open(Path(d) / "services.log", "w") as log:
            for name in walk_names:
                secs = args.walk_s if name == "flat_turns" else min(args.walk_s, 30.0)
                print(f"vision: {name} walk, {secs:g} s sim ...", file=sys.stderr, flush=True)
                walks.append(_walk_or_failure(name, secs, args.realtime, log))
        out["walks"] = walks
    out["load_1min"] = round(os.getloadavg()[0], 2)
    out["goals"] = {}
    if "accuracy" in out:
        out["goals"]["distance_error_le_5pct"] = (
            out["accuracy"]["max_abs_distance_error_pct"] <= GOAL_DISTANCE_PCT
        )
    flat = [w for w in out.get("walks", []) if w["walk"] == "flat_turns"]
    if flat:
        out["goals"]["no_false_obstacle_flat"] = flat[0].get("false_sightings") == 0
    out["wall_s"] = round(time.monotonic() - t0, 1)
    if args.json:
        print(json.dumps(out))
        return 0
    _print(out)
    return 0


def _print(out: dict) -> None:
    a = out.get("accuracy")
    if a:
        print(
            f"vision accuracy: {a['cases']} boxes, {a['misses']} missed, "
            f"{a['false_positives']} false detections"
        )
        print("near face m  found  mean |err| %  max |err| %  max |bearing err| deg")
        for d, r in a["by_distance"].items():
            print(
                f"{d:>10}  {r['cases']:5d}  {r['mean_abs_distance_error_pct']:12.2f}  "
                f"{r['max_abs_distance_error_pct']:11.2f}  {r['max_abs_bearing_error_deg']:10.2f}"
            )
    for w in out.get("walks", []):
        if "error" in w:
            print(f"walk {w['walk']:<15} failed: {w['error']}")
            continue
        print(
            f"walk {w['walk']:<15} {w['sim_s']:6.1f} s sim, {w['distance_m']:.2f} m: "
            f"{w['false_sightings']} false sightings ({w['false_per_minute']}/min, "
            f"{w['frames_with_obstacles']} of {w['frames']} frames)"
        )
    print(f"{out['mode']}, load {out['load_1min']}; goals: {out['goals']}")


if __name__ == "__main__":
    sys.exit(main())
