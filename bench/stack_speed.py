"""Speed of one lockstep experiment, shared by bench_gait and bench_sim: where a tick's time goes.

Measured in one run, on one scenario's model:
  bare_rtf          a Python loop of mujoco.mj_step on the scenario's model (the ceiling);
  in_process        the lockstep tick without Zenoh: SimEngine, the tick's state as wire
                    bytes, decoded and validated as the gait service does, the gait engine
                    stepped on it, its command encoded, decoded, applied, stepped. Per tick
                    (CPU ms, p50/p99): gait engine, sim (apply + physics), messages (encode
                    + decode of the tick's 5 state and 2 gait messages); its rtf on the wall
                    clock and on that CPU time (cpu_rtf: what an idle core would give);
  stack_rtf         `ragno run --lockstep` of the scenario (router, sim, gait as processes),
                    and each process's CPU a tick over the run (`cpu_ms_per_tick`: gait,
                    sim, physics when it has its own process, router, the runner);
  round_trip_ms     the stack's wall time a tick beyond the in-process CPU of the same tick:
                    what the processes, Zenoh and the router add (the services' own
                    work beyond the tick's, the hops; on a loaded host the waits for a
                    core);
  limiter           the stride limiter per new command (nothing cached), p50/p99 over a walk
                    whose command changes every tick (speed and turn rate), wall and CPU.
Wall-clock figures move with the machine's load: `load_1min` is reported beside them.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")


def load_1min() -> float:
    return round(os.getloadavg()[0], 2)


def _pct(values, q) -> float:
    return round(float(np.percentile(values, q)), 3) if len(values) else 0.0


def bare_rtf(sc, seconds: float = 4.0) -> float:
    """Real-time factor of a bare mj_step loop on the scenario's model (robot standing)."""
    import mujoco

    from ragno.twin.engine import SimEngine

    e = SimEngine(sc)
    m, d = e.m, e.d
    steps = int(seconds / m.opt.timestep)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return steps * m.opt.timestep / (time.perf_counter() - t0)


def _gait_engine(sc):
    """The engine `ragno run` gives the gait service for the scenario (its gait section)."""
    from ragno.gait import GaitEngine, GaitSettings
    from ragno.gait.settings import changes_from_scenario

    gait = sc.gait.type or "tripod"
    changes = {"gait": gait, **changes_from_scenario(sc.gait.params, gait), "lockstep": True}
    return GaitEngine(GaitSettings().updated(changes, source=f"{sc.source}: gait"))


def in_process(sc) -> dict:
    """The scenario's lockstep ticks in this process (module doc); per-tick costs."""
    from ragno.services.gait.outputs import joint_command, phase_message
    from ragno.services.gait.state import RobotState

    from ragno.msgs import keys
    from ragno.runtime import codec
    from ragno.twin import state, substeps
    from ragno.twin.engine import SimEngine

    substeps.load()  # the sim's compiled substep loop, as the sim has it
    eng = _gait_engine(sc)
    sim = SimEngine(sc)
    robot = RobotState()
    vec = np.empty(state.SIZE)
    timeline = [ev for ev in sc.timeline if ev.velocity is not None]
    ticks = int(round(sc.duration / sim.period))
    gait_ms, sim_ms, msg_ms = [], [], []
    # CPU time of this thread: on a shared host the wall clock also holds the waits for
    # a core, which are not the tick's cost
    clock = time.thread_time
    t_all = time.perf_counter()
    for k in range(1, ticks + 1):
        t0 = clock()
        state.fill(sim, vec, True, 0.0)
        payloads = state.payloads(vec, state.header_for(vec, k))
        robot.on_joints(codec.decode(keys.STATE_JOINTS, payloads[0]))
        robot.on_contacts(codec.decode(keys.STATE_CONTACTS, payloads[1]))
        robot.on_imu(codec.decode(keys.STATE_IMU, payloads[2]))
        codec.decode(keys.TRUTH_POSE, payloads[3])
        t = codec.decode(keys.SIM_CLOCK, payloads[4]).sim_time
        while timeline and timeline[0].t <= t + 1e-9:
            v = timeline.pop(0).velocity
            eng.set_velocity(v.vx, v.vy, v.wz)
        t1 = clock()
        out = eng.step(t, robot.sensors(t, True, eng.s.state_timeout))
        t2 = clock()
        cmd = joint_command(out, k)
        cmd.header.stamp.FromNanoseconds(int(round(t * 1e9)))
        robot.sent(k, t)
        phase = phase_message(out)
        phase.header.stamp.CopyFrom(cmd.header.stamp)
        codec.encode(phase)
        cmd = codec.decode(keys.CMD_JOINTS, codec.encode(cmd))
        t3 = clock()
        sim.apply(cmd)
        sim.step()
        t4 = clock()
        gait_ms.append(1e3 * (t2 - t1))
        msg_ms.append(1e3 * (t1 - t0 + t3 - t2))
        sim_ms.append(1e3 * (t4 - t3))
    wall = time.perf_counter() - t_all
    return {
        "ticks": ticks,
        "rtf": round(ticks * sim.period / wall, 2),
        "cpu_rtf": round(ticks * sim.period / (1e-3 * sum(gait_ms + sim_ms + msg_ms)), 2),
        "cpu_ms_per_tick": round(float(np.mean(gait_ms) + np.mean(sim_ms) + np.mean(msg_ms)), 3),
        "gait_tick_ms_p50": _pct(gait_ms, 50),
        "gait_tick_ms_p99": _pct(gait_ms, 99),
        "gait_tick_ms_mean": round(float(np.mean(gait_ms)), 3),
        "sim_tick_ms_p50": _pct(sim_ms, 50),
        "messages_ms_per_tick": round(float(np.mean(msg_ms)), 3),
        "final_x": round(float(sim.body_pose()[0]), 4),
    }


_ROLES = (("sim.worker", "physics"), ("ragno gait", "gait"), ("ragno sim", "sim"))
_ROLES += (("ragno router", "router"), ("zenohd", "router"))


def _stack_cpu(known: dict[int, str] | None = None) -> tuple[dict[str, float], dict[int, str]]:
    """CPU seconds so far of this process's children and theirs, by role (gait, sim,
    physics, router), and of this process (the runner: `ragno run`'s recorder); and the
    processes found ({pid: role}). With `known` only those are read: walking the whole
    of /proc costs ~5 ms of this process's CPU, which the runner's figure would count."""
    tck = os.sysconf("SC_CLK_TCK")
    out = {"runner": time.process_time()}
    if known is None:
        known = _stack_roles()
    for pid, role in known.items():
        try:
            with open(f"/proc/{pid}/stat") as f:
                st = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        out[role] = out.get(role, 0.0) + (int(st[11]) + int(st[12])) / tck
    return out, known


def _stack_roles() -> dict[int, str]:
    """{pid: role} of this process's descendants that are the stack's services."""
    parents = {os.getpid()}
    procs = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                st = f.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{name}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        procs.append((int(name), int(st[1]), cmd))
    for _ in range(3):  # children, grandchildren (a physics process), ...
        parents |= {pid for pid, ppid, _ in procs if ppid in parents}
    roles = {}
    for pid, _, cmd in procs:
        if pid in parents and pid != os.getpid():
            role = next((r for k, r in _ROLES if k in cmd), None)
            if role is not None:
                roles[pid] = role
    return roles


class _CpuWindow:
    """The stack's CPU by role between the run's first clock and its last (the start-up
    left out), sampled as the run reports its progress."""

    EVERY_S = 0.25  # wall s between samples

    def __init__(self):
        self.first: tuple[float, dict] | None = None
        self.last: tuple[float, dict] | None = None
        self._at = 0.0
        self._procs: dict[int, str] | None = None  # found at the first clock

    def __call__(self, sim_time: float, duration: float) -> None:
        if not sim_time > 0.0:  # no clock yet (-inf), or the first tick's
            return
        now = time.monotonic()
        if self.first is None or now - self._at >= self.EVERY_S or sim_time >= duration - 1e-6:
            cpu, self._procs = _stack_cpu(self._procs)
            sample = (sim_time, cpu)
            self._at = now
            if self.first is None:
                self.first = sample
            else:
                self.last = sample

    def per_tick_ms(self, period: float) -> dict[str, float]:
        if self.first is None or self.last is None or self.last[0] <= self.first[0]:
            return {}
        ticks = (self.last[0] - self.first[0]) / period
        a, b = self.first[1], self.last[1]
        return {k: round(1e3 * (b[k] - a.get(k, 0.0)) / ticks, 3) for k in b}


def stack(sc) -> dict:
    """`ragno run --lockstep` of the scenario: the whole stack's real-time factor, and its
    processes' CPU a tick (gait, sim, router, the runner's recorder) over the run."""
    from ragno.experiment.runner import run_scenario

    window = _CpuWindow()
    with tempfile.TemporaryDirectory() as d, open(Path(d) / "services.log", "w") as log:
        t0 = time.monotonic()
        m = run_scenario(sc, lockstep=True, log=log, progress=window)
        wall = time.monotonic() - t0
    return {
        "rtf": m["rtf"],
        "ticks": m["ticks"],
        "wall_s": round(wall, 1),
        "cpu_ms_per_tick": window.per_tick_ms(1.0 / 50.0),
        "final_x": m["final_pose"]["x"],
    }


def limiter_new_commands(gait: str = "tripod", commands: int = 150) -> dict:
    """The stride limiter per new command, nothing cached: a kinematic walk whose
    command changes every tick (speed and turn rate, some beyond what it can walk)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from kinsim import KinematicWalk

    from ragno.gait import GaitSettings
    from ragno.robot import kernels

    if kernels.ENABLED:  # as the gait service has them
        kernels.first_call_s()
    w = KinematicWalk(GaitSettings(gait=gait))
    for k in range(50):
        w.step({"velocity": (0.1, 0.0, 0.0)} if k == 0 else None)
    lim = w.eng.limiter
    rng = np.random.default_rng(15)
    ms, cpu, clamped = [], [], 0
    for _ in range(commands):
        v = (rng.uniform(-0.05, 0.3), rng.uniform(-0.05, 0.05), rng.uniform(-0.4, 0.4))
        w.eng.set_velocity(*v)
        spec = w.eng._spec()
        lim.clear_cache()
        t0, c0 = time.perf_counter(), time.thread_time()
        res = lim.limit(w.eng.strat.speed_scale * np.asarray(v), spec)
        cpu.append(1e3 * (time.thread_time() - c0))
        ms.append(1e3 * (time.perf_counter() - t0))
        clamped += res.scale < 1.0
        w.step()
    return {
        "gait": gait,
        "commands": commands,
        "clamped": clamped,
        "ms_p50": _pct(ms, 50),
        "ms_p99": _pct(ms, 99),
        "ms_max": round(max(ms), 3),
        # this thread's CPU time: the same without the waits for a core on a loaded host
        "cpu_ms_p50": _pct(cpu, 50),
        "cpu_ms_p99": _pct(cpu, 99),
        "load_1min": load_1min(),
    }


def experiment_speed(sc, with_stack: bool = True) -> dict:
    """Every figure of the module doc for one scenario, measured back to back."""
    from ragno.robot import kernels

    out = {"scenario": sc.name, "load_1min_before": load_1min()}
    # as the lockstep gait service has them (numba installed, RAGNO_KERNELS not 0)
    out["kernels_first_call_s"] = kernels.first_call_s() if kernels.ENABLED else {}
    out["bare_mj_step_rtf"] = round(bare_rtf(sc), 1)
    out["in_process"] = in_process(sc)
    if with_stack:
        st = out["stack"] = stack(sc)
        ip = out["in_process"]
        period_ms = 1e3 * sc.duration / max(1, ip["ticks"])
        wall_ms = period_ms / max(st["rtf"], 1e-9)
        out["round_trip_ms"] = round(wall_ms - ip["cpu_ms_per_tick"], 3)
        out["stack_vs_bare"] = round(st["rtf"] / out["bare_mj_step_rtf"], 4)
        out["goal_10x"] = st["rtf"] >= 10.0
    out["load_1min_after"] = load_1min()
    return out
