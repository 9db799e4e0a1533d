"""`ragno run SCENARIO [--json] [--lockstep] [--profile P]`: a scenario on the stack, its metrics.

The services run as separate processes over Zenoh, started from compose.yaml through
`ragno.launch.launcher.Stack`: first the router and the gait service (with the scenario's gait
and parameters as flags), then — once this process is connected and the initial
commands are out — the simulator (`--scenario FILE --duration D`). The timeline is
played on sim time (sim/clock), each command stamped with its time; in lockstep they are
all published before the sim starts (once the gait's subscriptions are known and it has
announced itself, its kernels loaded), the sim is
told how many (`--lockstep-inputs`: its clock counts them, and the gait steps no tick
before it has them all) and the gait service holds each for the tick whose sim time
reaches its stamp, so a run gives the same result however loaded the machine is
(docs/lockstep.md).
Metrics (ragno.experiment.metrics) come from truth/pose (ground truth), gait/phase and
state/joints.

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
import functools
import json
import math
import os
import socket
import sys
import tempfile
import time
import uuid
from pathlib import Path

from ragno.experiment.metrics import Recorder, metrics
from ragno.scenario import Scenario, ScenarioError, load_scenario

GOAL_LINGER_S = 1.0  # s of sim time a run with a goal goes on after reaching it
TIMEOUT_BASE_S = 60.0  # wall-clock limit of a run: this plus TIMEOUT_PER_SIM_S per sim second
TIMEOUT_PER_SIM_S = 20.0
DECLARATIONS_S = 0.3  # for the router to propagate our declarations before the first put
MATCHING_WAIT_S = 30.0  # lockstep: the longest wait for a command's subscriber to be known
ALIVE_ASK_S = 0.2  # lockstep: the longest wait for an answer about the gait's liveliness
ALIVE_POLL_S = 0.02  # between two questions (with no token to answer, one returns at once)
CLOCK_POLL_S = 0.2  # longest wait for a sim clock before checking the sim and the deadline
LOCKSTEP_POLL_S = 0.02  # lockstep: wall s between two looks at the run's progress
LAST_MESSAGES_S = 0.1  # after the end, for the last messages in flight
LAST_TICK_WAIT_S = 10.0  # lockstep: the longest wait for the last tick's messages
RUN_ROLE = "run"  # the certificate `ragno run` presents in secure mode (docs/security.md)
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
    parser.add_argument(
        "--quiet", action="store_true", help="no progress lines on stderr while it runs"
    )


class Progress:
    """A line on stderr every `every` sim seconds (sim time against wall time), so a long
    run shows it is alive and how fast it goes."""

    def __init__(self, every: float = 10.0, stream=None):
        self.every, self.next, self.t0 = every, 0.0, time.monotonic()
        self.stream = stream

    def __call__(self, t: float, duration: float) -> None:
        if t >= self.next:
            self.next = t + self.every
            wall = time.monotonic() - self.t0
            print(
                f"   sim {t:5.1f} / {duration:.0f} s   (wall {wall:5.1f} s)",
                file=self.stream or sys.stderr,
                flush=True,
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
        "auto": GaitType.GAIT_AUTO,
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


# ----------------------------------------------------------------------------- running
def _free_port() -> int:
    with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _peer_links(lockstep: bool) -> bool:
    """Lockstep services link to each other directly (peers that find each other through
    the router's gossip, no multicast) rather than through the router: every message of
    a tick crosses one hop instead of two. Not in secure mode (its links are TLS to the
    router only, gossip off) nor in real time."""
    from ragno.runtime import secure

    return lockstep and not os.environ.get(secure.ENV_DIR)


def _stack_env(robot: str, port: int, peer: bool = False) -> dict[str, str]:
    """The services' environment: their own robot name and router, this venv's `ragno`;
    with `peer`, peer sessions linked directly (`_peer_links`)."""
    bindir = str(Path(sys.executable).parent)
    env = {
        "RAGNO_ROBOT": robot,
        "RAGNO_ZENOH_PORT": str(port),
        "RAGNO_ROUTER_LISTEN": f"tcp/127.0.0.1:{port}",
        "PATH": bindir + os.pathsep + os.environ.get("PATH", ""),
    }
    if peer:
        env |= {"RAGNO_ZENOH_MODE": "peer", "RAGNO_ZENOH_MULTICAST": "0"}
    return env


def _sim_command(sc: Scenario, machine: str, step: list[str], vision: bool) -> list[str]:
    camera = CAMERA_FLAGS if vision and machine == "sim" else []
    duration = f"{sc.duration:g}"
    return ["ragno", machine, "--scenario", sc.source, "--duration", duration, *step, *camera]


def _parties(first: list[str], machine: str, lockstep: bool) -> list[str]:
    """The services the lockstep sim waits for besides the gait: the planner, vision and
    the reflex tick on sim time and acknowledge it (services/sim/README.md, Lockstep
    parties)."""
    if not lockstep or machine != "sim":
        return []
    return [s for s in ("planner", "reflex", "vision") if s in first]


def _party_overrides(parties: list[str]) -> dict:
    return {s: {"command": ["ragno", s, "--lockstep"]} for s in parties}


def _first_services(sc: Scenario, vision: bool) -> list[str]:
    """What runs before the sim: the gait; a path or a goal needs the planner (and the
    reflex: the autonomy stack); the vision profile adds the camera's obstacles."""
    planner = ["reflex", "planner"] if sc.goal is not None else []
    return ["gait", *planner, *(["vision"] if vision else [])]


def _open_session(port: int, peer: bool = False):
    """The runner's client session (a peer one with `peer`: `_peer_links`); in secure
    mode (RAGNO_SECURE_DIR) as the role `run`."""
    from ragno.runtime import secure
    from ragno.runtime.options import NodeOptions, open_session

    opts = NodeOptions(
        mode="peer" if peer else "client",
        connect=[f"tcp/127.0.0.1:{port}"],
        multicast=False,
        secure_dir=os.environ.get(secure.ENV_DIR) or None,
        role=RUN_ROLE,
    )
    opts.check()
    return open_session(opts)


class _Feeds:
    """The Recorder's subscriptions. The clock is taken on Zenoh's receiving thread (its
    arrival times are the run's wall clock); truth, gait phase, joint state, odometry and
    the fused pose wait in Zenoh's rings until the loop `take`s them (every
    LOCKSTEP_POLL_S in lockstep, at every clock in real time): a Python thread woken for
    each of a tick's messages would take a core from the stack's ticks on a 2-core host
    at the very moments the sim and the gait need one."""

    RING = 1 << 16  # messages a key's ring holds: minutes of ticks between two takes

    def __init__(self, session, robot: str, rec: Recorder):
        import zenoh

        from ragno.msgs import keys

        self._rings = [
            (
                spec,
                fn,
                session.declare_subscriber(spec.expr(robot), zenoh.handlers.RingChannel(self.RING)),
            )
            for spec, fn in (
                (keys.TRUTH_POSE, rec.on_pose),
                (keys.GAIT_PHASE, rec.on_phase),
                (keys.STATE_JOINTS, rec.on_joints),
                (keys.STATE_ODOM, rec.on_odometry),
                (keys.STATE_POSE, rec.on_fused),
            )
        ]
        clock = zenoh.handlers.Callback(
            lambda sample: self._decode(keys.SIM_CLOCK, rec.on_clock, sample), indirect=False
        )
        self._subs = [sub for _, _, sub in self._rings]
        self._subs.append(session.declare_subscriber(keys.SIM_CLOCK.expr(robot), clock))

    @staticmethod
    def _decode(spec, fn, sample) -> None:
        from ragno.runtime import codec

        try:
            fn(codec.decode(spec, sample.payload.to_bytes()))
        except codec.MessageError:
            pass

    def take(self) -> None:
        """What the rings hold, into the Recorder (each key in its order of arrival)."""
        for spec, fn, sub in self._rings:
            while (sample := sub.try_recv()) is not None:
                self._decode(spec, fn, sample)

    def undeclare(self) -> None:
        for sub in self._subs:
            sub.undeclare()


def gait_inputs(messages: list) -> int:
    """How many of the run's messages are commands for the gait (Clock.inputs counts them)."""
    from ragno.msgs import keys

    return sum(spec in (keys.CMD_VELOCITY, keys.CMD_GAIT) for _, spec, _ in messages)


class _Commands:
    """The scenario's commands, published in time order as the run reaches their time."""

    def __init__(self, session, robot: str, messages: list):
        from ragno.msgs import keys

        self._pubs = {
            k: session.declare_publisher(k.expr(robot))
            for k in (keys.CMD_VELOCITY, keys.CMD_GAIT, keys.CMD_PATH)
        }
        self._pending = list(messages)

    def wait_matched(self, timeout: float) -> None:
        """Until every key with a command to send has a subscriber this session knows of
        (a put before that reaches nobody); RuntimeError after `timeout` wall seconds."""
        deadline = time.monotonic() + timeout
        for spec in {spec for _, spec, _ in self._pending}:
            pub = self._pubs[spec]
            while not pub.matching_status.matching:
                if time.monotonic() >= deadline:
                    reader = "planner" if spec.template == "cmd/path" else "gait"
                    raise RuntimeError(
                        f"no subscriber of {spec.template} within {timeout:.0f} s: the "
                        f"{reader} is not reachable"
                    )
                time.sleep(0.01)

    def publish_due(self, until: float) -> None:
        from ragno.runtime import codec

        while self._pending and self._pending[0][0] <= until + 1e-9:
            _, spec, msg = self._pending.pop(0)
            self._pubs[spec].put(codec.encode(msg))


def _extras(stack, extra_services: dict[str, list[str] | None] | None):
    """The extra services as a stack of their own (no dependencies), or nothing."""
    extra = dict(extra_services or {})
    if not extra:
        return contextlib.nullcontext()
    overrides = {k: {"command": v} for k, v in extra.items() if v}
    return stack(services=list(extra), no_deps=True, overrides=overrides)


def _play(
    sc,
    rec: Recorder,
    feeds: _Feeds,
    sim,
    commands: _Commands,
    lead: float,
    deadline: float,
    progress,
):
    """Follow the sim clock, sending each command `lead` s ahead of its time, until the
    duration, the sim's exit or GOAL_LINGER_S after the goal (True), or `deadline` (False).

    With every command out already (lockstep: `lead` infinite) nothing waits for this loop,
    so it looks every LOCKSTEP_POLL_S rather than at every clock: waking at each of a fast
    run's ticks cost this process's main thread a third of a millisecond of CPU a tick, on
    the cores the stack's ticks need. The figures do not depend on it: the goal is judged
    on every truth pose (`Recorder.goal_reached_at`), the end cut to it (`_until_linger`)."""
    poll = LOCKSTEP_POLL_S if math.isinf(lead) else 0.0
    while time.monotonic() < deadline:
        rec.new_clock.wait(CLOCK_POLL_S)
        rec.new_clock.clear()
        if poll:
            time.sleep(poll)
        feeds.take()
        now = rec.sim_time
        if progress is not None:
            progress(now, sc.duration)
        commands.publish_due(now + lead)
        if now >= sc.duration - 1e-6 or sim.wait(timeout=0) is not None:
            return True
        reached = rec.goal_reached_at(sc.goal)
        if reached is not None and now >= reached + GOAL_LINGER_S:
            return True
    return False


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
    router_port: int | None = None,
) -> dict:
    """Bring up the stack for `sc`, play it, stop everything; returns `metrics`.

    `extra_services` maps more compose services (e.g. recorder, viewer) to a command
    override (None: compose's command); they start after the gait, before the sim, so
    they see the whole run, and stop after it. `progress(sim_time, duration)` is called
    as the run advances. `router_port`: join the router already listening there (several
    robots on one router, each its own `robot` name) instead of starting one.
    """
    from ragno.launch.launcher import Stack, find_compose_file

    profiles = list(profiles or [])
    machine = "hil" if "hil" in profiles else "sim"
    vision = "vision" in profiles
    robot = robot or f"run{uuid.uuid4().hex[:8]}"
    port = router_port or _free_port()
    step = ["--lockstep"] if lockstep else []
    peer = _peer_links(lockstep)
    gait_cmd = ["ragno", "gait", *gait_flags(sc), *step]
    sim_cmd = _sim_command(sc, machine, step, vision)
    timeout = timeout if timeout is not None else TIMEOUT_BASE_S + TIMEOUT_PER_SIM_S * sc.duration
    stack = functools.partial(
        Stack,
        compose_file or str(find_compose_file()),
        profiles=profiles,
        env=_stack_env(robot, port, peer),
        out=log if log is not None else sys.stderr,
    )
    rec = Recorder()
    msgs = _messages(sc)
    # Lockstep: every command goes out before the sim starts, stamped with its time; the
    # gait holds each for its tick, so nothing depends on how fast this process is.
    lead = math.inf if lockstep else 0.0
    first = _first_services(sc, vision)
    own_router = router_port is None
    parties = _parties(first, machine, lockstep)
    if parties:
        sim_cmd += ["--lockstep-parties", ",".join(parties)]
    if lockstep and machine == "sim":
        sim_cmd += ["--lockstep-inputs", str(gait_inputs(msgs))]
    overrides = {"gait": {"command": gait_cmd}, **_party_overrides(parties)}
    with stack(services=first, no_deps=not own_router, overrides=overrides):
        session = _open_session(port, peer)
        try:
            feeds = _Feeds(session, robot, rec)
            commands = _Commands(session, robot, msgs)
            time.sleep(DECLARATIONS_S)
            if lockstep:
                commands.wait_matched(MATCHING_WAIT_S)
                _wait_alive(session, robot, "gait", MATCHING_WAIT_S)
            commands.publish_due(lead)
            extras = _extras(stack, extra_services)
            deadline = time.monotonic() + timeout
            sim_stack = stack(
                services=[machine], no_deps=True, overrides={machine: {"command": sim_cmd}}
            )
            with extras, sim_stack as sim:
                if not _play(sc, rec, feeds, sim, commands, lead, deadline, progress):
                    raise RuntimeError(
                        f"the run did not finish within {timeout:.0f} s "
                        f"(sim time {rec.sim_time:.2f} of {sc.duration:g})"
                    )
                if lockstep:
                    _wait_last_tick(rec, LAST_TICK_WAIT_S, feeds)
                time.sleep(LAST_MESSAGES_S)
            feeds.take()
            feeds.undeclare()
        finally:
            session.close()
    _until_linger(rec, sc)
    return metrics(rec, sc)


def _wait_alive(session, robot: str, service: str, timeout: float) -> None:
    """Until `service` is announced (its liveliness token: a lockstep gait declares it once
    its compiled kernels are loaded), so that the sim's first clock, from which the run's
    real-time factor counts, finds it ready; RuntimeError after `timeout` wall seconds."""
    from ragno.msgs import keys

    key = keys.ALIVE.expr(robot, service)
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if any(r.ok is not None for r in session.liveliness().get(key, timeout=ALIVE_ASK_S)):
            return
        if left <= 0:
            raise RuntimeError(f"the {service} did not announce itself within {timeout:.0f} s")
        time.sleep(ALIVE_POLL_S)


def _wait_last_tick(rec: Recorder, timeout: float, feeds: _Feeds | None = None) -> None:
    """Until the last tick's messages are in (`Recorder.has_tick`; `feeds` taken into it),
    at most `timeout` wall seconds: a lockstep run's figures must not depend on how soon
    they came."""
    deadline = time.monotonic() + timeout
    while True:
        if feeds is not None:
            feeds.take()
        if rec.has_tick(rec.sim_time) or time.monotonic() >= deadline:
            return
        time.sleep(0.01)


def _until_linger(rec: Recorder, sc: Scenario) -> None:
    """A run with a goal is measured up to GOAL_LINGER_S after first reaching it: the sim
    is stopped on the wall clock a few ticks later or sooner, which a lockstep run's
    figures (the odometry's error among them) must not depend on."""
    reached = rec.first_reached(sc.goal) if rec.reached is not None else None
    if reached is not None:
        rec.cut(reached + GOAL_LINGER_S + 1e-9)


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
                progress=None if args.quiet else Progress(),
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
