"""`ragno run SCENARIO [--json] [--lockstep] [--profile P]`: run a scenario on the stack, print its metrics.

The services run as separate processes over Zenoh, started from compose.yaml through
`ragno.launch.launcher.Stack`: first the router and the gait service (with the scenario's gait
and parameters as flags), then — once this process is connected and the initial
commands are out — the simulator (`--scenario FILE --duration D`). The timeline is
played on sim time (sim/clock), each command stamped with its time; in lockstep they are
all published before the sim starts and the gait service holds each for the tick whose
sim time reaches its stamp, so a run gives the same result however loaded the machine is.
Metrics come from truth/pose (ground truth), gait/phase and state/joints.

A scenario with a `path` (or timeline goals) also starts the planner and sends it
cmd/path; with the `vision` profile the sim renders its camera and the vision service
runs, so the planner sees (and walks around) the scenario's obstacles. Such a run ends
`GOAL_LINGER_S` after the robot (ground truth) reached the goal, or at the duration, and
its metrics add whether and when the goal was reached, how far the robot strayed from
the straight path, and the least clearance between its footprint and each obstacle.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import socket
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ragno.msgs.stamps import stamp_s
from ragno.scenario import Scenario, ScenarioError, Terrain, ground_level, load_scenario

FALL_TILT_DEG = 45.0
FALL_CLEARANCE = 0.03  # m: body origin this close to the ground is a body on the ground
GOAL_TOLERANCE = 0.10  # m: truth this close to the goal has reached it
GOAL_LINGER_S = 1.0  # s of sim time a run with a goal goes on after reaching it
# The vision profile's camera: 160 x 120 sees a box to a few cm at 1.5 m and costs a
# quarter of the default 320 x 240 to render, JPEG-encode and analyse (2-core hosts).
CAMERA_FLAGS = ["--camera", "--camera-width", "160", "--camera-height", "120"]


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario file (docs/scenarios.md)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="the sim advances only when the gait answered (deterministic)",
    )
    parser.add_argument(
        "--profile",
        action="append",
        default=[],
        metavar="P",
        help="compose profile (default sim; hil drives the simulated firmware)",
    )
    parser.add_argument("--compose", metavar="FILE", help="compose file (default: compose.yaml)")
    parser.add_argument(
        "--log",
        metavar="FILE",
        help="write the services' output here (default: a temporary file, shown on failure)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=None,
        help="wall-clock limit, s (default: 60 + 20 x duration)",
    )


# --------------------------------------------------------------------------- commands
def gait_flags(sc: Scenario) -> list[str]:
    """The gait service's flags for the scenario's gait section (validated)."""
    from ragno.gait import GaitEngine, GaitSettings
    from ragno.gait.settings import changes_from_scenario

    gait = sc.gait.type or "tripod"
    changes = {"gait": gait, **changes_from_scenario(sc.gait.params, gait)}
    GaitEngine(GaitSettings().updated(changes, source=f"{sc.source}: gait"))  # ConfigError
    flags = []
    for k, v in changes.items():
        name = "--" + k.replace("_", "-")
        if isinstance(v, bool):
            flags.append(name if v else "--no-" + k.replace("_", "-"))
        else:
            flags += [name, str(v)]
    return flags


def _path_msg(waypoints):
    from ragno.msgs import Path, Waypoint

    return Path(
        frame_id="world",
        waypoints=[Waypoint(x=w.x, y=w.y, yaw=math.radians(w.yaw_deg or 0.0)) for w in waypoints],
    )


def _messages(sc: Scenario):
    """(t, key spec, message) for every timeline command and the path, in time order."""
    from ragno.msgs import GaitCommand, GaitParams, GaitType, VelocityCommand, keys

    gtype = {
        "tripod": GaitType.GAIT_TRIPOD,
        "wave": GaitType.GAIT_WAVE,
        "ripple": GaitType.GAIT_RIPPLE,
    }
    actions = {
        "walk": GaitCommand.ACTION_WALK,
        "stand": GaitCommand.ACTION_STAND,
        "sit": GaitCommand.ACTION_SIT,
        "stop": GaitCommand.ACTION_STOP,
    }
    out = [(0.0, keys.CMD_PATH, _path_msg(sc.path))] if sc.path else []
    for ev in sc.timeline:
        if ev.goal is not None:
            out.append((ev.t, keys.CMD_PATH, _path_msg([ev.goal])))
        if ev.velocity is not None:
            out.append(
                (
                    ev.t,
                    keys.CMD_VELOCITY,
                    VelocityCommand(vx=ev.velocity.vx, vy=ev.velocity.vy, wz=ev.velocity.wz),
                )
            )
        if ev.gait is not None or ev.action is not None:
            cmd = GaitCommand()
            if ev.gait is not None:
                if ev.gait.type:
                    cmd.gait = gtype[ev.gait.type]
                cmd.params.CopyFrom(GaitParams(**ev.gait.params))
            if ev.action is not None:
                cmd.action = actions[ev.action]
            out.append((ev.t, keys.CMD_GAIT, cmd))
    for m in out:
        m[2].header.stamp.FromNanoseconds(int(round(m[0] * 1e9)))
    return out


# --------------------------------------------------------------------------- metrics
def ground_height(terrain: Terrain, x: float, y: float) -> float:
    """Height of the scenario's ground under (x, y) (rough and holes: their mean level)."""
    return ground_level(terrain, x, y)


@dataclass
class Recorder:
    """What the run produced, collected from the Zenoh callbacks."""

    poses: list = field(default_factory=list)  # (t, x, y, z, roll, pitch, yaw)
    margins: list = field(default_factory=list)  # (t, margin, gait, clamp reason)
    currents: list = field(default_factory=list)
    clocks: list = field(default_factory=list)  # (sim_time, wall)
    reached: float | None = None  # sim time the goal was reached
    lock: threading.Lock = field(default_factory=threading.Lock)
    new_clock: threading.Event = field(default_factory=threading.Event)

    def on_pose(self, m) -> None:
        with self.lock:
            self.poses.append((stamp_s(m), m.x, m.y, m.z, m.roll, m.pitch, m.yaw))

    def on_phase(self, m) -> None:
        with self.lock:
            self.margins.append((stamp_s(m), m.stability_margin, m.gait, m.clamp_reason))

    def on_joints(self, m) -> None:
        with self.lock:
            self.currents.append(m.supply_current_a)

    def on_clock(self, m) -> None:
        with self.lock:
            self.clocks.append((m.sim_time, time.monotonic()))
        self.new_clock.set()

    def goal_reached_at(self, goal) -> float | None:
        """Sim time the truth pose first came within GOAL_TOLERANCE of `goal` (None: not yet)."""
        if goal is None:
            return None
        with self.lock:
            if self.reached is None and self.poses:
                t, x, y = self.poses[-1][:3]
                if math.hypot(x - goal.x, y - goal.y) < GOAL_TOLERANCE:
                    self.reached = t
            return self.reached

    @property
    def sim_time(self) -> float:
        with self.lock:
            return self.clocks[-1][0] if self.clocks else -math.inf


def metrics(rec: Recorder, sc: Scenario) -> dict:
    """The run's figures (README of `ragno run`: docs/gait.md)."""
    with rec.lock:
        p = np.array(sorted(rec.poses)) if rec.poses else np.zeros((0, 7))
        ph = list(rec.margins)
        clocks = list(rec.clocks)
        cur = list(rec.currents)
    if len(p) < 2:
        raise RuntimeError("no ground-truth poses were received (did the sim run?)")
    t = p[:, 0]
    dec = p[:: max(1, int(round(0.1 / max(1e-6, np.median(np.diff(t))))))]  # ~10 Hz
    distance = float(np.sum(np.hypot(np.diff(dec[:, 1]), np.diff(dec[:, 2]))))
    span = float(t[-1] - t[0])
    half = p[t >= t[0] + span / 2]
    steady = float(np.hypot(*(half[-1, 1:3] - half[0, 1:3])) / max(1e-9, half[-1, 0] - half[0, 0]))
    tilt = np.degrees(np.arccos(np.clip(np.cos(p[:, 4]) * np.cos(p[:, 5]), -1, 1)))
    clearance = np.array([z - ground_height(sc.terrain, x, y) for x, y, z in p[:, 1:4]])
    valid = [m for m in ph if m[1] > -1.0 + 1e-9]  # -1: the gait was not initialised
    gaits = [m[2] for m in ph]
    switches = sum(1 for a, b in zip(gaits, gaits[1:], strict=False) if a != b)
    reasons = sorted({m[3] for m in ph if m[3]})
    rtf = 0.0
    if len(clocks) >= 2 and clocks[-1][1] > clocks[0][1]:
        rtf = (clocks[-1][0] - clocks[0][0]) / (clocks[-1][1] - clocks[0][1])
    names = {1: "tripod", 2: "wave", 3: "ripple"}
    return {
        "scenario": sc.name,
        "duration_s": round(span, 3),
        "distance_m": round(distance, 4),
        "displacement_m": round(float(np.hypot(*(p[-1, 1:3] - p[0, 1:3]))), 4),
        "mean_speed_mps": round(distance / max(span, 1e-9), 4),
        "steady_speed_mps": round(steady, 4),
        "final_pose": {
            "x": round(float(p[-1, 1]), 4),
            "y": round(float(p[-1, 2]), 4),
            "yaw_deg": round(math.degrees(p[-1, 6]), 2),
        },
        "max_tilt_deg": round(float(tilt.max()), 2),
        "steady_tilt_deg": round(float(tilt[t >= t[0] + span / 2].max()), 2),
        "min_stability_margin_m": round(min(m[1] for m in valid), 4) if valid else None,
        "fell": bool(tilt.max() > FALL_TILT_DEG or clearance.min() < FALL_CLEARANCE),
        "gait_switches": switches,
        "final_gait": names.get(gaits[-1], "?") if gaits else None,
        "rtf": round(rtf, 3),
        "supply_current_a": round(float(np.mean(cur)), 3) if cur else None,
        "clamp_reasons": reasons[:6],
        "ticks": len(clocks),
        **_goal_metrics(p, sc),
    }


def _goal_metrics(p: np.ndarray, sc: Scenario) -> dict:
    """Goal reached (and when), deviation from the straight path, clearance to obstacles."""
    from ragno.robot.plane import polygon_distance, robot_footprint, transform

    out: dict = {}
    goal = sc.goal
    if goal is not None:
        d = np.hypot(p[:, 1] - goal.x, p[:, 2] - goal.y)
        hit = np.nonzero(d < GOAL_TOLERANCE)[0]
        out["goal_reached"] = bool(d[-1] < GOAL_TOLERANCE)
        out["goal_distance_m"] = round(float(d[-1]), 4)
        out["time_to_goal_s"] = round(float(p[hit[0], 0] - p[0, 0]), 3) if len(hit) else None
        # Straying: the distance from the polyline start -> waypoints (or start -> goal).
        line = [(sc.start.x, sc.start.y)] + [(w.x, w.y) for w in (sc.path or [goal])]
        dev = [
            min(_point_segment_distance(x, y, a, b) for a, b in zip(line, line[1:], strict=False))
            for x, y in p[:: max(1, len(p) // 500), 1:3]
        ]
        out["max_deviation_m"] = round(float(max(dev)), 4)
    if sc.obstacles:
        from ragno.robot.geometry import ROBOT

        fp = robot_footprint()  # body and standing feet
        bx, by = ROBOT.body_size[0] / 2, ROBOT.body_size[1] / 2
        body = [(bx, by), (-bx, by), (-bx, -by), (bx, -by)]
        rows = p[:: max(1, len(p) // 1000)]
        obs = []
        for ob in sc.obstacles:
            box = list(ob.corners())
            feet = min(
                polygon_distance(transform(fp, x, y, yaw), box) for x, y, yaw in rows[:, [1, 2, 6]]
            )
            trunk = min(
                polygon_distance(transform(body, x, y, yaw), box)
                for x, y, yaw in rows[:, [1, 2, 6]]
            )
            obs.append(
                {
                    "x": ob.x,
                    "y": ob.y,
                    "min_clearance_m": round(float(feet), 4),
                    "body_clearance_m": round(float(trunk), 4),
                }
            )
        out["obstacles"] = obs
        out["min_clearance_m"] = min(o["min_clearance_m"] for o in obs)
    return out


def _point_segment_distance(x: float, y: float, a, b) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    n = dx * dx + dy * dy
    t = 0.0 if n == 0 else max(0.0, min(1.0, ((x - a[0]) * dx + (y - a[1]) * dy) / n))
    return math.hypot(x - a[0] - t * dx, y - a[1] - t * dy)


# ----------------------------------------------------------------------------- running
def _free_port() -> int:
    with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_scenario(
    sc: Scenario,
    lockstep: bool = False,
    profiles: list[str] | None = None,
    compose_file: str | None = None,
    log=None,
    timeout: float | None = None,
    robot: str | None = None,
    extra_services: dict[str, list[str] | None] | None = None,
    progress=None,
) -> dict:
    """Bring up the stack for `sc`, play it, stop everything; returns `metrics`.

    `extra_services` maps more compose services (e.g. recorder, viewer) to a command
    override (None: compose's command); they start after the gait, before the sim, so
    they see the whole run, and stop after it. `progress(sim_time, duration)` is called
    as the run advances.
    """
    import zenoh

    from ragno.launch.launcher import Stack, find_compose_file
    from ragno.msgs import keys
    from ragno.runtime import codec

    profiles = list(profiles or [])
    machine = "hil" if "hil" in profiles else "sim"
    compose_file = compose_file or str(find_compose_file())
    port = _free_port()
    robot = robot or f"run{uuid.uuid4().hex[:8]}"
    bindir = str(Path(sys.executable).parent)
    env = {
        "RAGNO_ROBOT": robot,
        "RAGNO_ZENOH_PORT": str(port),
        "RAGNO_ROUTER_LISTEN": f"tcp/127.0.0.1:{port}",
        "PATH": bindir + os.pathsep + os.environ.get("PATH", ""),
    }
    step = ["--lockstep"] if lockstep else []
    gait_cmd = ["ragno", "gait", *gait_flags(sc), *step]
    vision = "vision" in profiles
    sim_cmd = [
        "ragno",
        machine,
        "--scenario",
        sc.source,
        "--duration",
        f"{sc.duration:g}",
        *step,
        *(CAMERA_FLAGS if vision and machine == "sim" else []),
    ]
    # A path or a goal needs the planner; the vision profile adds the camera's obstacles.
    first = ["gait", *(["planner"] if sc.goal is not None else []), *(["vision"] if vision else [])]
    timeout = timeout if timeout is not None else 60.0 + 20.0 * sc.duration
    out = log if log is not None else sys.stderr
    rec = Recorder()
    msgs = _messages(sc)
    # Lockstep: every command goes out before the sim starts, stamped with its time; the
    # gait holds each for its tick, so nothing depends on how fast this process is.
    lead = math.inf if lockstep else 0.0
    with Stack(
        compose_file,
        profiles=profiles,
        services=first,
        env=env,
        overrides={"gait": {"command": gait_cmd}},
        out=out,
    ) as _gait_stack:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps("client"))
        conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
        session = zenoh.open(conf)
        try:
            subs = []
            for spec, fn in (
                (keys.TRUTH_POSE, rec.on_pose),
                (keys.GAIT_PHASE, rec.on_phase),
                (keys.STATE_JOINTS, rec.on_joints),
                (keys.SIM_CLOCK, rec.on_clock),
            ):

                def cb(sample, spec=spec, fn=fn):
                    try:
                        fn(codec.decode(spec, sample.payload.to_bytes()))
                    except codec.MessageError:
                        pass

                subs.append(session.declare_subscriber(spec.expr(robot), cb))
            pubs = {
                k: session.declare_publisher(k.expr(robot))
                for k in (keys.CMD_VELOCITY, keys.CMD_GAIT, keys.CMD_PATH)
            }
            time.sleep(0.3)  # let the router propagate our declarations
            pending = list(msgs)

            def publish_due(until: float) -> None:
                while pending and pending[0][0] <= until + 1e-9:
                    _, spec, msg = pending.pop(0)
                    pubs[spec].put(codec.encode(msg))

            publish_due(lead)
            extra = dict(extra_services or {})
            extras = (
                contextlib.nullcontext()
                if not extra
                else Stack(
                    compose_file,
                    profiles=profiles,
                    services=list(extra),
                    no_deps=True,
                    env=env,
                    overrides={k: {"command": v} for k, v in extra.items() if v},
                    out=out,
                )
            )
            deadline = time.monotonic() + timeout
            with (
                extras,
                Stack(
                    compose_file,
                    profiles=profiles,
                    services=[machine],
                    no_deps=True,
                    env=env,
                    overrides={machine: {"command": sim_cmd}},
                    out=out,
                ) as sim,
            ):
                while time.monotonic() < deadline:
                    rec.new_clock.wait(0.2)
                    rec.new_clock.clear()
                    now = rec.sim_time
                    if progress is not None:
                        progress(now, sc.duration)
                    publish_due(now + lead)
                    if now >= sc.duration - 1e-6 or sim.wait(timeout=0) is not None:
                        break
                    reached = rec.goal_reached_at(sc.goal)
                    if reached is not None and now >= reached + GOAL_LINGER_S:
                        break
                else:
                    raise RuntimeError(
                        f"the run did not finish within {timeout:.0f} s "
                        f"(sim time {rec.sim_time:.2f} of {sc.duration:g})"
                    )
                time.sleep(0.1)  # the last messages
            for s in subs:
                s.undeclare()
        finally:
            session.close()
    return metrics(rec, sc)


def _print_human(m: dict) -> None:
    fp = m["final_pose"]
    print(f"scenario {m['scenario']}: {m['duration_s']:.1f} s sim at {m['rtf']:.2f}x real time")
    print(
        f"  distance {m['distance_m']:.3f} m, mean {m['mean_speed_mps']:.3f} m/s, steady "
        f"{m['steady_speed_mps']:.3f} m/s"
    )
    print(f"  final pose x={fp['x']:.3f} y={fp['y']:.3f} yaw={fp['yaw_deg']:.1f} deg")
    print(
        f"  max tilt {m['max_tilt_deg']:.1f} deg (second half {m['steady_tilt_deg']:.1f}), "
        f"min stability margin {m['min_stability_margin_m']} m, fell: {m['fell']}"
    )
    print(
        f"  gait switches {m['gait_switches']} (final {m['final_gait']}), supply "
        f"{m['supply_current_a']} A"
    )
    for r in m["clamp_reasons"]:
        print(f"  clamped: {r}")
    if "goal_reached" in m:
        print(
            f"  goal reached: {m['goal_reached']} (at {m['time_to_goal_s']} s, final "
            f"distance {m['goal_distance_m']:.3f} m), max deviation from the path "
            f"{m['max_deviation_m']:.3f} m"
        )
    for ob in m.get("obstacles", []):
        print(
            f"  obstacle at x={ob['x']:.2f} y={ob['y']:.2f}: min clearance "
            f"{ob['min_clearance_m']:.3f} m (footprint), {ob['body_clearance_m']:.3f} m "
            f"(body)"
        )


def run(args: argparse.Namespace) -> int:
    from ragno.config import ConfigError
    from ragno.launch.launcher import StackError

    try:
        sc = load_scenario(args.scenario)
        gait_flags(sc)
    except ScenarioError as exc:
        print(f"ragno run: bad scenario: {exc}", file=sys.stderr)
        return 2
    except ConfigError as exc:
        print(f"ragno run: bad scenario: {exc}", file=sys.stderr)
        return 2
    log_path = (
        Path(args.log)
        if args.log
        else Path(tempfile.mkstemp(prefix=f"ragno-run-{sc.name}-", suffix=".log")[1])
    )
    with open(log_path, "w") as log:
        try:
            m = run_scenario(
                sc,
                lockstep=args.lockstep,
                profiles=args.profile,
                compose_file=args.compose,
                log=log,
                timeout=args.timeout,
            )
        except (StackError, RuntimeError) as exc:
            log.flush()
            print(f"ragno run: {exc}\n--- last service output ({log_path}):", file=sys.stderr)
            print(
                "".join(log_path.read_text(errors="replace").splitlines(True)[-30:]),
                file=sys.stderr,
            )
            return 1
    if not args.log:
        log_path.unlink(missing_ok=True)
    if args.json:
        print(json.dumps(m))
    else:
        _print_human(m)
    return 0
