"""Gait figures on the simulated robot (lockstep): speed, margin, current, drift; slope tilt; speed.

    ragno bench gait [--json] [--duration S] [--speed-only]

Each gait walks flat ground commanded faster than it can go, so the stride limiter
clamps it to its own top speed; then the tripod climbs a 10 degree slope with leveling
on and off. Everything runs as in `ragno run --lockstep` (sim and gait as processes over
Zenoh). Goals (docs/gait.md): tripod >= 0.16 m/s, drift < 5 % of the distance walked,
tilt < 3 deg on the slope with leveling. `timing` (in process, no sim): the engine's ms
per tick on the kinematic tripod walk at 0.16 m/s, and the stride limiter's ms per new
command (a cache miss), walkable as asked and clamped. `speed` (bench/stack_speed.py): for
the flat tripod walk (scenarios/walk-tripod.yaml) and the rough-ground wave walk
(scenarios/rough.yaml), the whole stack's lockstep real-time factor against a bare mj_step
loop of the same model measured in the same run, and a tick's costs (gait tick, sim tick,
messages, round trip); and the stride limiter per new command, p50/p99, with the command
changing every tick. Goal: both walks >= 10x real time (issue 15), limiter p99 <= 2 ms.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))  # the test harnesses (kinsim)

from ragno.experiment.runner import run_scenario  # noqa: E402
from ragno.scenario import load_scenario, parse_scenario  # noqa: E402

sys.path.insert(0, str(REPO / "bench"))
import stack_speed  # noqa: E402

SPEED_WALKS = ("walk-tripod", "rough")  # the flat tripod and the rough-ground wave walk

FLAT = """name: bench-{gait}
description: {gait} on flat ground, commanded faster than it can walk
terrain: {{kind: flat}}
gait: {{type: {gait}}}
timeline:
  - {{t: 0.5, velocity: {{vx: 0.4}}}}
duration: {duration}
"""
SLOPE = """name: bench-slope-{name}
description: tripod up a 10 degree slope, leveling {name}
terrain: {{kind: slope, angle_deg: 10, axis: x}}
gait: {{type: tripod, leveling: {leveling}}}
timeline:
  - {{t: 0.5, velocity: {{vx: 0.10}}}}
duration: {duration}
"""


def _run(text: str, tmp: Path, log) -> dict:
    path = tmp / "scenario.yaml"
    path.write_text(text)
    sc = parse_scenario(text, str(path))
    return run_scenario(sc, lockstep=True, log=log)


def gait_timing(ticks: int = 300, rounds: int = 3) -> dict:
    """Engine ms per tick (kinematic walk) and stride limiter ms per new command."""
    import numpy as np
    from kinsim import KinematicWalk

    from ragno.gait import GaitSettings

    def walk(n):
        w, ts = KinematicWalk(GaitSettings(gait="tripod")), []
        for k in range(n):
            t = time.perf_counter()
            w.step({"velocity": (0.16, 0.0, 0.0)} if k == 0 else None)
            ts.append(time.perf_counter() - t)
        return w, 1000 * float(np.mean(ts[30:]))

    engine = min(walk(ticks)[1] for _ in range(rounds))
    w, _ = walk(60)
    spec, lim = w.eng._spec(), w.eng.limiter

    def miss(v):
        lim.clear_cache()
        t = time.perf_counter()
        lim.limit(v, spec)
        return 1000 * (time.perf_counter() - t)

    return {
        "engine_ms_per_tick": round(engine, 3),
        "limiter_ms_new_command": round(
            float(np.median([miss((0.10, 0.0, 0.0)) for _ in range(15)])), 2
        ),
        "limiter_ms_new_command_clamped": round(
            float(np.median([miss((0.4, 0.0, 0.0)) for _ in range(15)])), 2
        ),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--duration", type=float, default=8.0, help="sim s per flat walk (8)")
    ap.add_argument(
        "--speed-only",
        action="store_true",
        help="only the speed figures (the stack's real-time factor, tick costs, limiter)",
    )
    args = ap.parse_args(argv)
    out: dict = {"speed": speed()}
    if args.speed_only:
        return _print_speed(out, args.json)
    out.update({"gaits": {}, "slope": {}})
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as d, open(Path(d) / "services.log", "w") as log:
        tmp = Path(d)
        for gait in ("tripod", "ripple", "wave"):
            dur = args.duration * (1.5 if gait == "wave" else 1.0)
            m = _run(FLAT.format(gait=gait, duration=dur), tmp, log)
            dist = max(m["distance_m"], 1e-9)
            out["gaits"][gait] = {
                "steady_speed_mps": m["steady_speed_mps"],
                "min_stability_margin_m": m["min_stability_margin_m"],
                "supply_current_a": m["supply_current_a"],
                "distance_m": m["distance_m"],
                "drift_pct": round(100 * abs(m["final_pose"]["y"]) / dist, 2),
                "yaw_drift_deg": m["final_pose"]["yaw_deg"],
                "max_tilt_deg": m["max_tilt_deg"],
                "clamped_by": m["clamp_reasons"][:1],
                "fell": m["fell"],
                "rtf": m["rtf"],
            }
        for name, leveling in (("on", "true"), ("off", "false")):
            m = _run(SLOPE.format(name=name, leveling=leveling, duration=args.duration), tmp, log)
            out["slope"][f"leveling_{name}"] = {
                "steady_tilt_deg": m["steady_tilt_deg"],
                "max_tilt_deg": m["max_tilt_deg"],
                "steady_speed_mps": m["steady_speed_mps"],
                "min_stability_margin_m": m["min_stability_margin_m"],
                "supply_current_a": m["supply_current_a"],
                "fell": m["fell"],
            }
    tri = out["gaits"]["tripod"]
    out["goals"] = {
        "tripod_speed_ge_0.16": tri["steady_speed_mps"] >= 0.16,
        "drift_lt_5pct": all(g["drift_pct"] < 5 for g in out["gaits"].values()),
        "slope_tilt_lt_3deg_leveled": out["slope"]["leveling_on"]["steady_tilt_deg"] < 3,
        "never_fell": not any(g["fell"] for g in (*out["gaits"].values(), *out["slope"].values())),
    }
    out["wall_s"] = round(time.monotonic() - t0, 1)
    out["timing"] = gait_timing()
    if args.json:
        print(json.dumps(out))
    else:
        print("gait     speed m/s  margin mm  current A  drift %  yaw deg  limited by")
        for g, r in out["gaits"].items():
            print(
                f"{g:8s} {r['steady_speed_mps']:9.3f} {1000 * r['min_stability_margin_m']:10.1f}"
                f" {r['supply_current_a']:10.2f} {r['drift_pct']:8.2f} "
                f"{r['yaw_drift_deg']:8.2f}  {(r['clamped_by'] or ['-'])[0]}"
            )
        for k, r in out["slope"].items():
            print(
                f"10 deg slope, {k.replace('_', ' ')}: tilt {r['steady_tilt_deg']:.1f} deg "
                f"(max {r['max_tilt_deg']:.1f}), {r['steady_speed_mps']:.3f} m/s"
            )
        tm = out["timing"]
        print(
            f"engine {tm['engine_ms_per_tick']:.2f} ms/tick; stride limiter per new command "
            f"{tm['limiter_ms_new_command']:.1f} ms ({tm['limiter_ms_new_command_clamped']:.1f} "
            f"ms clamped); {out['wall_s']:.0f} s wall"
        )
        print(
            "goals: " + ", ".join(f"{k} {'ok' if v else 'MISSED'}" for k, v in out["goals"].items())
        )
        _print_speed(out, False)
    return 0 if all(out["goals"].values()) else 1


def speed() -> dict:
    """The speed figures (module doc): both walks, then the limiter per new command."""
    from ragno.robot import kernels

    # in this process: compiled on a fresh checkout, else loaded from numba's cache
    took = kernels.first_call_s() if kernels.ENABLED else {}
    out: dict = {"kernels": {"enabled": kernels.ENABLED, "first_call_s": took}}
    out["walks"] = {}
    for i, name in enumerate(SPEED_WALKS, 1):
        print(f"[speed {i}/{len(SPEED_WALKS)}] {name} ...", file=sys.stderr, flush=True)
        sc = load_scenario(REPO / "scenarios" / f"{name}.yaml")
        out["walks"][name] = stack_speed.experiment_speed(sc)
    out["limiter"] = {g: stack_speed.limiter_new_commands(g) for g in ("tripod", "wave")}
    out["goal_limiter_p99_2ms"] = all(v["ms_p99"] <= 2.0 for v in out["limiter"].values())
    return out


def _print_speed(out: dict, as_json: bool) -> int:
    sp = out["speed"]
    if as_json and "gaits" not in out:
        print(json.dumps(out))
        return 0
    if as_json:
        return 0
    print(
        "lockstep walk   stack rtf  bare mj_step rtf  gait ms p50/p99  sim ms  msgs ms"
        "  round trip ms  load"
    )
    for name, w in sp["walks"].items():
        ip = w["in_process"]
        print(
            f"{name:15s} {w['stack']['rtf']:9.2f} {w['bare_mj_step_rtf']:17.1f} "
            f"{ip['gait_tick_ms_p50']:8.2f}/{ip['gait_tick_ms_p99']:<6.2f} "
            f"{ip['sim_tick_ms_p50']:7.2f}"
            f" {ip['messages_ms_per_tick']:8.2f} {w['round_trip_ms']:14.2f}  {w['load_1min_after']}"
        )
    k = sp["kernels"]
    print(
        f"compiled kernels: {'on' if k['enabled'] else 'off (numba missing, or RAGNO_KERNELS=0)'}, "
        f"first call {k['first_call_s']} s"
    )
    for g, r in sp["limiter"].items():
        print(
            f"stride limiter per new command ({g}, {r['commands']}, {r['clamped']} clamped): "
            f"p50 {r['ms_p50']:.2f} ms, p99 {r['ms_p99']:.2f} ms (CPU {r['cpu_ms_p50']:.2f} / "
            f"{r['cpu_ms_p99']:.2f} ms; load {r['load_1min']})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
