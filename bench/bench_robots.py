"""Many robots on one router in real time: how many whole stacks keep 50 Hz, CPU per robot.

    ragno bench robots [--json] [--max N] [--window S]

For N = 1, 2, ... robots (RAGNO_ROBOT names benchr1..N), each robot is a whole stack of
its own — sim (its own MuJoCo world), gait, reflex — and all are clients of one router.
Each walks tripod at 0.1 m/s on flat ground in real time. Over a window of walking the
bench measures per robot: the sim's real-time factor (sim time / wall time), the rates
of sim/clock and of the gait's cmd/joints (the goal: 50 Hz each, within 4 %), and the
CPU its processes used (from /proc: utime + stime, in cores); the router's CPU apart.
The reference is the single robot of the same run: CPU per robot at N over that at 1.
It stops at --max, or once a sim falls to half real time. Real-time
figures depend on the load: the output gives the load average beside them. First, one
robot in lockstep gives the CPU a control tick costs its processes — a figure the load
changes little — and from it the cores a robot needs at 50 Hz and how many robots the
machine's cores would carry when nothing else runs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))  # the test harness: free ports, a stack's env

from local_stack import free_port, router_client, stack_env  # noqa: E402

from ragno.launch.launcher import Stack, StackError  # noqa: E402

RATE_HZ = 50.0
KEEP = 0.96  # a robot keeps 50 Hz when its sim and its gait both do within 4 %
GIVE_UP_RTF = 0.5  # more robots are not tried once a sim runs at half real time
WALK = """name: bench-robot
terrain: {kind: flat}
gait: {type: tripod}
duration: 3600
"""
SPEED = 0.1  # m/s, tripod
WARMUP_S = 3.0  # walking before the window: the gait's first stride, the router's routes
CLK_TCK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    """utime + stime of one process, s (0 once it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return 0.0
    fields = stat[stat.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _descendants(roots: list[int]) -> set[int]:
    """The processes under `roots` (the sim's physics process under the sim, ...)."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            ppid = int(stat[stat.rindex(")") + 2 :].split()[1])
            children.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), list(roots)
    while todo:
        p = todo.pop()
        if p not in out:
            out.add(p)
            todo += children.get(p, [])
    return out


class Robot:
    """One robot's stack and what the bench sees of it."""

    def __init__(self, name: str, port: int, scenario: Path, log, lockstep: bool = False):
        self.name = name
        step = ["--lockstep"] if lockstep else []
        sim = ["ragno", "sim", "--scenario", str(scenario), *step]
        self.stack = Stack(
            str(REPO / "compose.yaml"),
            services=["gait", "reflex", "sim"],
            no_deps=True,
            env={**stack_env(name, port), "PATH": _path()},
            overrides={"sim": {"command": sim}, "gait": {"command": ["ragno", "gait", *step]}},
            out=log,
        )
        self.lock = threading.Lock()
        self.clocks = 0
        self.sim_time = 0.0
        self.commands = 0

    def pids(self, services=("gait", "reflex", "sim")) -> set[int]:
        roots = [self.stack.pid(s) for s in services]
        return _descendants([p for p in roots if p])

    def cpu_by_service(self) -> dict[str, float]:
        """CPU s of each service with its children (the sim's physics process)."""
        return {s: sum(map(_cpu_s, self.pids((s,)))) for s in ("sim", "gait", "reflex")}

    def on_clock(self, m) -> None:
        with self.lock:
            self.clocks += 1
            self.sim_time = m.sim_time

    def on_command(self, _m) -> None:
        with self.lock:
            self.commands += 1

    def sample(self) -> tuple[float, int, int, float, float]:
        with self.lock:
            clocks, commands, sim_time = self.clocks, self.commands, self.sim_time
        return time.monotonic(), clocks, commands, sim_time, sum(map(_cpu_s, self.pids()))


def _path() -> str:
    return str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", "")


def _subscribe(session, robot: Robot) -> list:
    from ragno.msgs import keys
    from ragno.runtime import codec

    subs = []
    for spec, fn in ((keys.SIM_CLOCK, robot.on_clock), (keys.CMD_JOINTS, robot.on_command)):

        def cb(sample, spec=spec, fn=fn):
            fn(codec.decode(spec, sample.payload.to_bytes()))

        subs.append(session.declare_subscriber(spec.expr(robot.name), cb))
    return subs


def _walk(session, robot: Robot) -> None:
    from ragno.msgs import VelocityCommand, keys
    from ragno.runtime import codec

    cmd = VelocityCommand(vx=SPEED)
    cmd.header.stamp.FromNanoseconds(0)  # due at once
    session.put(keys.CMD_VELOCITY.expr(robot.name), codec.encode(cmd))


def measure(n: int, port: int, router_pid: int, window: float, tmp: Path, log) -> dict:
    """N robots up on the router at `port`, walking; their figures over `window` s."""
    scenario = tmp / "walk.yaml"
    scenario.write_text(WALK)
    robots = [Robot(f"benchr{k}", port, scenario, log) for k in range(1, n + 1)]
    session = router_client(port)
    subs = []
    try:
        for r in robots:
            r.stack.start(timeout=180)
            subs += _subscribe(session, r)
        for r in robots:
            _walk(session, r)
        time.sleep(WARMUP_S)
        load = os.getloadavg()[0]
        first, c0 = [r.sample() for r in robots], _cpu_s(router_pid)
        time.sleep(window)
        last, c1 = [r.sample() for r in robots], _cpu_s(router_pid)
        return {
            "robots": n,
            "load_avg_1min": round(load, 2),
            "router_cpu_cores": round((c1 - c0) / (last[0][0] - first[0][0]), 3),
            "per_robot": [
                _figures(r.name, a, b) for r, a, b in zip(robots, first, last, strict=True)
            ],
        }
    finally:
        for s in subs:
            s.undeclare()
        session.close()
        for r in reversed(robots):
            r.stack.stop()


def lockstep_cost(port: int, window: float, tmp: Path, log) -> dict:
    """One robot in lockstep: the CPU of its processes per control tick, whatever the
    load does to the wall clock, and so the cores a robot needs at 50 Hz."""
    scenario = tmp / "walk.yaml"
    scenario.write_text(WALK)
    robot = Robot("benchr-lockstep", port, scenario, log, lockstep=True)
    session = router_client(port)
    subs: list = []
    try:
        robot.stack.start(timeout=180)
        subs = _subscribe(session, robot)
        _walk(session, robot)
        time.sleep(WARMUP_S)
        a, sa = robot.sample(), robot.cpu_by_service()
        time.sleep(window)
        b, sb = robot.sample(), robot.cpu_by_service()
    finally:
        for s in subs:
            s.undeclare()
        session.close()
        robot.stack.stop()
    ticks = (b[3] - a[3]) * RATE_HZ
    per_tick = (b[4] - a[4]) / max(ticks, 1.0)
    return {
        "ticks": int(round(ticks)),
        "rtf": round((b[3] - a[3]) / (b[0] - a[0]), 3),
        "cpu_ms_per_tick": round(1000 * per_tick, 3),
        "cores_at_50hz": round(per_tick * RATE_HZ, 3),
        "cpu_ms_per_tick_by_service": {
            k: round(1000 * (sb[k] - sa[k]) / max(ticks, 1.0), 3) for k in sa
        },
        "robots_per_machine_estimate": int((os.cpu_count() or 1) // (per_tick * RATE_HZ))
        if per_tick > 0
        else None,
    }


def _figures(name: str, a, b) -> dict:
    wall = b[0] - a[0]
    clock_hz, cmd_hz = (b[1] - a[1]) / wall, (b[2] - a[2]) / wall
    rtf = (b[3] - a[3]) / wall
    return {
        "robot": name,
        "cpu_cores": round((b[4] - a[4]) / wall, 3),
        "sim_rtf": round(rtf, 3),
        "clock_hz": round(clock_hz, 1),
        "gait_hz": round(cmd_hz, 1),
        "kept_50hz": bool(min(clock_hz, cmd_hz) >= KEEP * RATE_HZ and rtf >= KEEP),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--max", type=int, default=4, help="most robots tried (4)")
    ap.add_argument("--window", type=float, default=10.0, help="s of walking measured (10)")
    args = ap.parse_args(argv)
    port = free_port()
    levels = []
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="ragno-bench-robots-") as d:
        tmp = Path(d)
        with open(tmp / "services.log", "w") as log:
            router = Stack(
                str(REPO / "compose.yaml"),
                services=["router"],
                env={**stack_env("benchr0", port), "PATH": _path()},
                out=log,
            )
            with router:
                router_pid = router.pid("router")
                cost = lockstep_cost(port, args.window, tmp, log)
                if not args.json:
                    _print_cost(cost)
                stopped = None
                for n in range(1, args.max + 1):
                    try:
                        lv = measure(n, port, router_pid, args.window, tmp, log)
                    except StackError as exc:
                        # the machine is full: the robots already walking (their control
                        # path in the real-time class) leave a new stack too little CPU
                        stopped = {"robots": n, "why": str(exc).splitlines()[0]}
                        if not args.json:
                            print(f"{n} robot(s): not started: {stopped['why']}")
                        break
                    levels.append(lv)
                    if not args.json:
                        _print_level(lv, levels[0])
                    if any(r["sim_rtf"] < GIVE_UP_RTF for r in lv["per_robot"]):
                        break
    out = {**_result(levels, time.monotonic() - t0), "lockstep_cost": cost}
    out["not_started"] = stopped
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"robots that kept 50 Hz together: {out['robots_real_time']} "
            f"(cores {os.cpu_count()}); {out['wall_s']:.0f} s wall"
        )
    return 0


def _mean_cpu(lv: dict) -> float:
    return sum(r["cpu_cores"] for r in lv["per_robot"]) / len(lv["per_robot"])


def _result(levels: list[dict], wall: float) -> dict:
    ok = [lv["robots"] for lv in levels if all(r["kept_50hz"] for r in lv["per_robot"])]
    ref = _mean_cpu(levels[0]) if levels else 0.0
    for lv in levels:
        lv["cpu_per_robot_cores"] = round(_mean_cpu(lv), 3)
        lv["cpu_per_robot_vs_one"] = round(_mean_cpu(lv) / ref, 2) if ref else None
    return {
        "levels": levels,
        "robots_real_time": max(ok, default=0),
        "cores": os.cpu_count(),
        "reference": "one robot alone in the same run",
        "wall_s": round(wall, 1),
    }


def _print_cost(c: dict) -> None:
    print(
        f"one robot in lockstep: {c['cpu_ms_per_tick']:.2f} ms of CPU a tick (sim, gait, "
        f"reflex) at {c['rtf']:.2f}x real time: {c['cores_at_50hz']:.2f} cores at 50 Hz, so "
        f"~{c['robots_per_machine_estimate']} robots on {os.cpu_count()} idle cores"
    )
    parts = c["cpu_ms_per_tick_by_service"].items()
    print("  CPU ms a tick: " + ", ".join(f"{k} {v:.2f}" for k, v in parts))


def _print_level(lv: dict, ref: dict) -> None:
    cpu = _mean_cpu(lv)
    print(
        f"{lv['robots']} robot(s), load {lv['load_avg_1min']}: CPU per robot {cpu:.2f} "
        f"cores ({cpu / _mean_cpu(ref):.2f}x one alone), router "
        f"{lv['router_cpu_cores']:.2f} cores"
    )
    for r in lv["per_robot"]:
        print(
            f"  {r['robot']}: sim {r['sim_rtf']:.2f}x real time, clock {r['clock_hz']:.1f} Hz, "
            f"gait {r['gait_hz']:.1f} Hz, CPU {r['cpu_cores']:.2f}, "
            f"{'kept 50 Hz' if r['kept_50hz'] else 'MISSED 50 Hz'}"
        )


if __name__ == "__main__":
    sys.exit(main())
