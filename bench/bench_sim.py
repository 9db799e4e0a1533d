"""Real-time factors of the simulator: bare mj_step, the physics alone, the service with Zenoh I/O.

All on the same model in the same run, walking the scripted tripod (commands computed
before timing, so IK is not counted):
  rtf_bare_mj_step  a Python loop of mujoco.mj_step replaying the walk's controls;
  rtf_physics       SimEngine: apply + step (servo loops, switches, watchdog) + filling
                    the tick's state vector, no I/O; its substep loop compiled as the
                    sim has it (`physics_loop_compiled`: ragno/twin/substeps.py);
  rtf_service       `ragno sim` as real time runs it (physics process + service process),
                    unpaced, publishing everything at 50 Hz over Zenoh to a
                    process that answers every clock with a command;
  rtf_service_in_process  the same with --no-physics-process (the loop in the service);
  rtf_lockstep      the service with its physics process in lockstep, answered by that
                    process each tick; rtf_lockstep_in_process the same with the loop in the
                    service's process (lockstep's default layout, `SimService.own_process`).
io_cost_vs_bare: the physics loop's wall time in I/O a tick (handing the tick over,
taking the commands; the loop measures it, `io_us_per_tick` in the sim's health) over
the bare loop's time a tick. service_slowdown_vs_bare: the whole difference service vs
physics, (1/rtf_service - 1/rtf_physics) / (1/rtf_bare_mj_step): every cost and wait the
network adds to the physics' rate. The goal (issue: "the service's I/O costs at most 30 %
of the bare loop's rate") is checked on both. *_service_cpu_us_per_tick is the CPU time of
this (the service) process a tick: with the physics process, all of it is I/O, on the
other core. lockstep_round_trip_us: the lockstep tick's wall time beyond the physics' own
(publishing, the answer's way back); *_messages_per_tick: what the peer received a tick.
`stack` (bench/stack_speed.py, skipped with --no-io): the whole stack (router, sim, gait)
walking scenarios/walk-tripod.yaml in lockstep, its real-time factor against a bare
mj_step loop of that model in the same run, and the tick's costs (gait, sim, messages,
round trip).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout
# The test harnesses (kinsim, scripted) live with the tests.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from ragno.scenario import load_scenario, parse_scenario  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import stack_speed  # noqa: E402

SCENARIO = "name: bench\nduration: 3600\n"
CYCLE_TICKS = 50  # the scripted walk repeats every second (50 ticks)


def _commands(period: float):
    from scripted import tripod_command

    return [tripod_command(k * period + 1.0, vx=0.08) for k in range(CYCLE_TICKS)]


def bench_physics(seconds: float) -> dict:
    """SimEngine walking, and the bare mj_step loop replaying the very same controls."""
    from ragno.twin import substeps
    from ragno.twin.engine import SimEngine

    compiled = substeps.load() is not None  # as the sim steps (the Python loop's bits)
    e = SimEngine(parse_scenario(SCENARIO))
    cmds = _commands(e.period)
    ticks = int(seconds / e.period)
    start = mujoco.MjData(e.m)
    mujoco.mj_copyData(start, e.m, e.d)
    # Record the engine's controls (an untimed pass) so the bare loop does the same walk.
    controls = np.zeros((ticks * e.substeps, e.m.nu))
    orig, i = mujoco.mj_step, [0]

    def recording(m, d):
        controls[i[0]] = d.ctrl
        i[0] += 1
        orig(m, d)

    mujoco.mj_step = recording
    substeps.ready = False  # the Python loop calls mj_step through the binding
    try:
        for k in range(ticks):
            e.apply(cmds[k % CYCLE_TICKS])
            e.step()
    finally:
        mujoco.mj_step = orig
        substeps.ready = compiled
    end_pose = e.body_pose()

    bare = mujoco.MjData(e.m)
    mujoco.mj_copyData(bare, e.m, start)
    m, ctrl = e.m, bare.ctrl
    t0 = time.perf_counter()
    for row in controls:
        ctrl[:] = row
        orig(m, bare)
    wall_bare = time.perf_counter() - t0

    from ragno.twin import state

    vec = np.empty(state.SIZE)
    mujoco.mj_copyData(e.d, e.m, start)
    e.reset()
    t0 = time.perf_counter()
    current = 0.0
    for k in range(ticks):
        e.apply(cmds[k % CYCLE_TICKS])
        e.step()
        state.fill(e, vec, True, 0.0)
        current += e.supply_current()
    wall = time.perf_counter() - t0
    sim_t = ticks * e.period
    return {
        "rtf_bare_mj_step": sim_t / wall_bare,
        "bare_step_us": 1e6 * wall_bare / len(controls),
        "bare_same_walk": bool(np.allclose(bare.qpos[:3], end_pose[:3], atol=1e-6)),
        "rtf_physics": sim_t / wall,
        "physics_loop_compiled": compiled,
        "tick_us": 1e6 * wall / ticks,
        "walk_distance_m": float(e.body_pose()[0]),
        "supply_current_walking_a": current / ticks,
    }


def bench_standing(seconds: float) -> dict:
    from ragno.twin.engine import SimEngine

    e = SimEngine(parse_scenario(SCENARIO))
    ticks = int(seconds / e.period)
    current = 0.0
    for _ in range(ticks):
        e.step()
        current += e.supply_current()
    return {"supply_current_standing_a": current / ticks}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _peer(endpoint: str, robot: str, role: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, __file__, "--_peer", role, endpoint, robot],
        stdout=subprocess.PIPE,
        stdin=subprocess.PIPE,
        text=True,
    )


def bench_service(seconds: float, lockstep: bool, process: bool = True) -> dict:
    from ragno.services.sim.service import SimService
    from ragno.services.sim.settings import SimSettings

    from ragno.runtime.node import Node
    from ragno.runtime.options import NodeOptions

    robot = f"bench{uuid.uuid4().hex[:8]}"
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    opts = NodeOptions(robot=robot, multicast=False, listen=[endpoint])
    cfg = SimSettings(
        lockstep=lockstep,
        duration=seconds,
        realtime_factor=1000.0,
        noise=True,
        physics_process=process,
    )
    with Node("sim", opts, params=cfg, install_signals=False) as node:
        svc = SimService(node, cfg, parse_scenario(SCENARIO))
        peer = _peer(endpoint, robot, "gait" if lockstep else "realtime")
        assert peer.stdout is not None and peer.stdin is not None
        if peer.stdout.readline().strip() != "ready":
            raise RuntimeError("bench peer did not start")
        time.sleep(0.5)  # let the peers match their declarations
        cpu0 = time.process_time()
        if process:
            if svc.run_process() != 0:
                raise RuntimeError("the physics process failed")
        else:
            svc.run_here()
        # This process's CPU time (the Zenoh threads too): with the physics process it is
        # all I/O (decoding, validating, relaying, the puts), on the other core.
        cpu = time.process_time() - cpu0
        fig = svc.figures
        time.sleep(0.3)
        peer.stdin.close()
        got = json.loads(peer.stdout.readline() or "{}")
        peer.wait(timeout=10)
    # the physics process's layout (real time's default) has the plain name
    mode = "rtf_lockstep" if lockstep else "rtf_service"
    name = mode if process else mode + "_in_process"
    ticks = max(1, int(fig.get("tick", 1)) - 1)
    return {
        name: fig.get("sim_time", 0.0) / max(svc.run_wall, 1e-9),
        # The loop's wall time in publishing (building the bytes, handing them over)
        # and taking the commands, measured by the loop itself.
        f"{name}_io_us_per_tick": fig.get("io_us_per_tick", 0.0),
        f"{name}_service_cpu_us_per_tick": 1e6 * cpu / ticks,
        f"{name}_messages_received": got.get("received", 0),
        f"{name}_messages_per_tick": round(got.get("received", 0) / ticks, 2),
        f"{name}_commands_applied": fig.get("commands_applied", 0),
        f"{name}_stale": fig.get("commands_stale", 0),
        f"{name}_timeouts": fig.get("lockstep_timeouts", 0),
    }


def _peer_main(role: str, endpoint: str, robot: str) -> int:
    """The other side, in its own process: counts every state message and answers each
    sim/clock with the scripted walk's command (tick = the clock's in lockstep, else 0)."""
    import zenoh

    from ragno.msgs import JointCommand, keys
    from ragno.runtime import codec

    conf = zenoh.Config()
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    count = [0]
    lockstep = role == "gait"
    answer = role != "count"
    cmds = [c.SerializeToString() for c in _commands(0.02)]
    try:
        pub = session.declare_publisher(
            keys.CMD_JOINTS.expr(robot),
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=True,
        )

        def on_clock(sample) -> None:
            clock = codec.decode(keys.SIM_CLOCK, sample.payload.to_bytes())
            cmd = JointCommand()
            cmd.ParseFromString(cmds[clock.tick % CYCLE_TICKS])
            cmd.tick = clock.tick if lockstep else 0
            cmd.header.stamp.CopyFrom(clock.header.stamp)
            cmd.header.seq = clock.tick
            pub.put(cmd.SerializeToString())

        def on_state(sample) -> None:
            count[0] += 1

        subs = [session.declare_subscriber(keys.SIM_CLOCK.expr(robot), on_clock)] if answer else []
        subs += [
            session.declare_subscriber(k.expr(robot), on_state)
            for k in (
                keys.STATE_JOINTS,
                keys.STATE_CONTACTS,
                keys.STATE_IMU,
                keys.TRUTH_POSE,
                keys.SIM_CLOCK,
            )
        ]
        print("ready", flush=True)
        sys.stdin.read()
        for sub in subs:
            sub.undeclare()
        print(json.dumps({"received": count[0]}), flush=True)
    finally:
        session.close()
    return 0


# Each figure and the details measured in the same pass.
_COMPANIONS = {
    "rtf_bare_mj_step": ("bare_step_us", "bare_same_walk"),
    "rtf_physics": ("tick_us", "walk_distance_m", "supply_current_walking_a"),
}


_LAYOUTS = (
    "rtf_service",
    "rtf_service_in_process",
    "rtf_lockstep",
    "rtf_lockstep_in_process",
)


def best(out: dict, rounds: list[dict]) -> None:
    """Merge, per figure, the round where it was highest (other work shares the cores)."""
    for key in [k for k in rounds[0] if k in _COMPANIONS or k in _LAYOUTS]:
        top = max(rounds, key=lambda r: r[key])
        out[key] = top[key]
        for k, v in top.items():
            if k in _COMPANIONS.get(key, ()) or (k.startswith(key + "_")):
                out[k] = v
        out[key + "_rounds"] = [round(r[key], 2) for r in rounds]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_sim", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="sim seconds per figure")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument(
        "--repeat",
        type=int,
        default=3,
        help="rounds; each figure is the best round (the machine is shared)",
    )
    ap.add_argument("--no-io", action="store_true", help="skip the Zenoh figures")
    ap.add_argument("--_peer", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args._peer:
        return _peer_main(*args._peer)
    out: dict = {"timestep_s": 0.002, "control_rate_hz": 50.0, "cpus": os.cpu_count()}
    rounds = max(1, args.repeat)
    best(out, [bench_physics(args.seconds) for _ in range(rounds)])
    out.update(bench_standing(2.0))
    if not args.no_io:
        n = max(1, rounds - 1)
        best(out, [bench_service(args.seconds, lockstep=False) for _ in range(n)])
        best(out, [bench_service(args.seconds, lockstep=False, process=False) for _ in range(n)])
        best(out, [bench_service(args.seconds, lockstep=True) for _ in range(n)])
        best(out, [bench_service(args.seconds, lockstep=True, process=False) for _ in range(n)])
        bare_tick_us = out["bare_step_us"] * round(0.02 / 0.002)
        # The I/O's share of the bare loop: the physics loop's time in I/O per tick over
        # the bare loop's time per tick; and the whole slowdown of the service against
        # the physics alone, the same way (it also holds every wait for the other side).
        out["io_cost_vs_bare"] = out["rtf_service_io_us_per_tick"] / bare_tick_us
        out["io_cost_vs_bare_in_process"] = (
            out["rtf_service_in_process_io_us_per_tick"] / bare_tick_us
        )
        slow = 1 / out["rtf_service"] - 1 / out["rtf_physics"]
        out["service_slowdown_vs_bare"] = slow * out["rtf_bare_mj_step"]
        out["service_vs_physics"] = out["rtf_service"] / out["rtf_physics"]
        out["lockstep_round_trip_us"] = 1e6 * 0.02 / out["rtf_lockstep"] - out["tick_us"]
        walk = load_scenario(Path(__file__).resolve().parent.parent / "scenarios/walk-tripod.yaml")
        out["stack"] = stack_speed.experiment_speed(walk)
    out["goal_physics_20x"] = out["rtf_physics"] >= 20.0
    if "io_cost_vs_bare" in out:
        out["goal_io_30pct"] = (
            out["io_cost_vs_bare"] <= 0.30 and out["service_slowdown_vs_bare"] <= 0.30
        )
    if args.json:
        print(json.dumps(out, indent=None, sort_keys=False))
    else:
        for k, v in out.items():
            print(f"{k:34} {v:.4g}" if isinstance(v, float) else f"{k:34} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
