"""The simulator service: Ragno in MuJoCo on a scenario's terrain, the same keys as the robot, real time or lockstep.

Lockstep protocol (DESIGN.md §6; the gait service implements the other side):
  tick k (k = 1, 2, ...; sim time (k-1)/control_rate) the sim publishes, in this order,
  state/joints, state/contacts, state/imu, truth/pose, then sim/clock (tick=k,
  lockstep=true), all stamped with the tick's sim time. It then waits for a
  JointCommand with `tick == k` (others are stale: counted, ignored), applies it and
  advances one control period. While it waits it republishes tick k (same tick, same
  stamps) every `lockstep_resend` s, so a late gait or a lost message costs nothing but
  time; a repeated tick asks for the answer again. Until the first command ever
  arrives it never gives up (a slow-starting gait loses nothing: sim time stays at 0);
  afterwards, if no answer comes within `lockstep_timeout` (wall s) it logs, keeps the
  previous targets (the watchdog counts in sim time) and goes on.
Real time: the same publications every control period, paced to the wall clock
(× realtime_factor), clock with lockstep=false; every command received since the last
tick is applied in order (tick ignored).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen camera; must precede `import mujoco`

import argparse  # noqa: E402
import logging  # noqa: E402
import queue  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402

from ragno.config import Config, ConfigError, add_config_args, config_from_args, param  # noqa: E402
from ragno.msgs import (  # noqa: E402
    BodyPose,
    Clock,
    CompressedImage,
    FootContacts,
    Health,
    Imu,
    JointState,
    keys,
)
from ragno.node import Node, NodeOptions, add_node_args, node_options_from_args, run_main  # noqa: E402
from ragno.scenario import Scenario, ScenarioError, load_scenario, parse_scenario  # noqa: E402

log = logging.getLogger("ragno.sim")
logging.getLogger("OpenGL").setLevel(logging.WARNING)   # PyOpenGL's start-up chatter
DEFAULT_SCENARIO = "name: flat\ndescription: flat ground, no timeline\nduration: 3600\n"


@dataclass
class SimConfig(Config):
    scenario: str = param("", help="scenario file (docs/scenarios.md); empty: flat ground")
    lockstep: bool = param(False, help="advance a tick only when the gait answered it")
    duration: float = param(0.0, min=0.0, max=1e7,
                            help="stop after this much sim time, s (0: run until stopped)")
    control_rate: float = param(50.0, min=5.0, max=500.0, help="state/command rate, Hz")
    timestep: float = param(0.002, min=0.0002, max=0.01, help="physics step, s")
    solver_iterations: int = param(50, min=1, max=500, help="MuJoCo Newton iterations")
    realtime_factor: float = param(1.0, min=0.01, max=1000.0,
                                   help="real-time mode: sim seconds per wall second")
    lockstep_timeout: float = param(2.0, min=0.01, max=3600.0,
                                    help="lockstep: wall s to wait for a tick's command")
    lockstep_resend: float = param(0.5, min=0.01, max=60.0,
                                   help="lockstep: republish the awaited tick this often (wall s)")
    watchdog_ms: float = param(250.0, min=10.0, max=60000.0,
                               help="hold the pose after this long without commands (sim ms)")
    noise: bool = param(True, help="sensor noise (quantisation is always on)")
    seed: int = param(0, min=0, help="noise seed (0: the scenario's seed)")
    gyro_bias: float = param(0.005, min=-1.0, max=1.0, help="yaw-rate gyro bias, rad/s")
    switch_force: float = param(1.0, min=0.01, max=100.0, help="foot switch closes above, N")
    switch_hysteresis: float = param(0.4, min=0.0, max=50.0,
                                     help="foot switch opens below switch_force minus this, N")
    camera: bool = param(False, help="render the front camera (MUJOCO_GL=egl)")
    camera_width: int = param(320, min=16, max=1920)
    camera_height: int = param(240, min=16, max=1080)
    camera_rate: float = param(10.0, min=0.1, max=60.0, help="frames per sim second")
    jpeg_quality: int = param(80, min=10, max=100)
    io_thread: bool = param(False, help="real time: put each tick's messages from an I/O "
                                        "thread (in order), not the physics thread")
    batch_state: bool = param(True, help="send a tick's state in one Zenoh batch, flushed by "
                                         "the express clock (else every message express)")


# Parameters that may change while running (the rest shape the model: restart).
LIVE = {"realtime_factor", "lockstep_timeout", "lockstep_resend", "watchdog_ms",
        "camera_rate", "jpeg_quality", "duration"}


def engine_params(cfg: SimConfig):
    from services.sim.engine import EngineParams
    from services.sim.sensors import SensorParams

    sensors = SensorParams(noise=cfg.noise, gyro_bias=cfg.gyro_bias,
                           switch_close_n=cfg.switch_force,
                           switch_open_n=max(0.0, cfg.switch_force - cfg.switch_hysteresis))
    return EngineParams(timestep=cfg.timestep, control_rate=cfg.control_rate,
                        watchdog_s=cfg.watchdog_ms / 1000.0, seed=cfg.seed,
                        solver_iterations=cfg.solver_iterations, sensors=sensors,
                        offscreen=(cfg.camera_width, cfg.camera_height))


def scenario_of(cfg: SimConfig) -> Scenario:
    if not cfg.scenario:
        return parse_scenario(DEFAULT_SCENARIO, "<built-in flat>")
    return load_scenario(cfg.scenario)


def _new_msgs() -> tuple:
    return (JointState(), FootContacts(), Imu(), BodyPose(), Clock())


class _Sender(threading.Thread):
    """Real time: puts each tick's five messages, in order, ticks in order, off the
    physics thread. The physics thread fills a free slot of a small ring (the snapshot
    of the tick: messages are copies of the state) and goes on; if the ring is full it
    waits (counted as its I/O time), so a slow network slows the sim, never drops."""

    def __init__(self, pubs: tuple, depth: int = 4):
        super().__init__(name="sim-io", daemon=True)
        self.pubs = pubs
        self._slots = [_new_msgs() for _ in range(depth)]
        self._next = 0
        self._free = threading.Semaphore(depth)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self.cpu = 0.0          # thread CPU time in puts, s (the benchmark counts it as I/O)
        self.ticks = 0

    def submit(self, fill) -> None:
        self._free.acquire()
        slot = self._slots[self._next]
        self._next = (self._next + 1) % len(self._slots)
        fill(slot)
        self._queue.put(slot)

    def run(self) -> None:
        while (slot := self._queue.get()) is not None:
            c = time.thread_time()
            try:
                for pub, msg in zip(self.pubs, slot, strict=True):
                    pub.put(msg)
            except Exception:  # noqa: BLE001 - a failed put must not stop the sim
                log.exception("sim: publishing a tick failed")
            finally:
                self.cpu += time.thread_time() - c
                self.ticks += 1
                self._free.release()

    def close(self) -> None:
        """Put what is queued, then stop."""
        self._queue.put(None)
        self.join(timeout=10.0)


class SimService:
    """The engine on the network: publishers, the command queue, the two time modes."""

    def __init__(self, node: Node, cfg: SimConfig, scenario: Scenario):
        from services.sim.engine import SimEngine

        self.node, self.cfg, self.scenario = node, cfg, scenario
        self.engine = SimEngine(scenario, engine_params(cfg))
        for note in self.engine.sm.terrain.notes:
            log.info("terrain: %s", note)
        node.set_clock(lambda: self.engine.time)
        state = (keys.STATE_JOINTS, keys.STATE_CONTACTS, keys.STATE_IMU, keys.TRUTH_POSE)
        if cfg.batch_state:
            # One Zenoh batch a tick: the state messages are queued (not express) and the
            # express sim/clock, at the same priority, flushes them with it in order. The
            # registry's state profile is express, which costs a write() per message
            # (~50 us each here); receivers see the same keys, order and reliability.
            state = tuple(replace(k, qos=replace(k.qos, express=False)) for k in state)
        # The sim builds its state from physics arrays every tick; receivers validate
        # every message, so the sender-side check is skipped on this hot path.
        self.pubs = [node.publisher(k, validate=False) for k in state]
        self.clock_pub = node.publisher(keys.SIM_CLOCK, validate=False)
        # One message object a key, refilled every tick (the engine assigns every field
        # it sends, so the bytes are those of a freshly built message).
        self._all_pubs = (*self.pubs, self.clock_pub)
        self._msgs = _new_msgs()
        self._sender: _Sender | None = None
        self.commands: queue.Queue = queue.Queue(maxsize=10000)
        self.cmd_key = keys.CMD_JOINTS.expr(node.robot)
        node.subscribe(keys.CMD_JOINTS, self._on_command)
        self.stale = 0
        self.timeouts = 0
        self.answered = False           # lockstep: a command for the current tick ever came
        self.resent = 0
        self._instabilities = 0
        self.dropped = 0
        self._rtf = 0.0
        self._rtf_mark = (time.monotonic(), 0.0)
        self._last_reject_log = 0.0
        self.camera = None
        self._next_frame = 0.0
        if cfg.camera:
            self._start_camera()
        for name, fn in (("rtf", lambda: self._rtf), ("tick", lambda: self.engine.tick),
                         ("sim_time", lambda: self.engine.time),
                         ("commands_applied", lambda: self.engine.commands_applied),
                         ("commands_rejected", self.rejected),
                         ("commands_stale", lambda: self.stale),
                         ("lockstep_timeouts", lambda: self.timeouts),
                         ("lockstep_resent", lambda: self.resent),
                         ("supply_current_a", self.engine.supply_current),
                         ("camera_frames", lambda: self.camera.frames if self.camera else 0)):
            node.add_stat(name, fn)
        node.on_params(self._on_params)

    # ------------------------------------------------------------------- inputs
    def _on_command(self, msg) -> None:
        try:
            self.commands.put_nowait(msg)
        except queue.Full:
            self.dropped += 1

    def rejected(self) -> int:
        """Commands dropped by the codec (malformed, out of range) plus by the engine."""
        return self.node.rejected.get(self.cmd_key, 0) + self.engine.commands_rejected

    def _apply(self, cmd) -> None:
        why = self.engine.apply(cmd)
        if why is not None and time.monotonic() - self._last_reject_log > 1.0:
            self._last_reject_log = time.monotonic()
            log.warning("rejected a JointCommand: %s (%d rejected)", why, self.rejected())

    def _on_params(self, new: Config) -> None:
        changed = {k for k, v in new.to_dict().items() if getattr(self.cfg, k) != v}
        fixed = changed - LIVE
        if fixed:
            raise ConfigError(f"{', '.join(sorted(fixed))} cannot change while running; "
                              f"live: {', '.join(sorted(LIVE))}")
        self.engine.p = replace(self.engine.p, watchdog_s=new.watchdog_ms / 1000.0)
        if self.camera:
            self.camera.quality = new.jpeg_quality
        self.cfg = new

    # ------------------------------------------------------------------ outputs
    def _fill(self, m: tuple, lockstep: bool) -> None:
        """The tick's five messages into `m` (one message object a key, refilled: the
        engine assigns every field it sends, so the bytes are a fresh message's)."""
        e = self.engine
        # One stamp for the tick, set here (the Publisher would compute the same one from
        # the node's clock, the sim time, for each message); it puts them with their seq.
        sec, nanos = divmod(int(e.time * 1e9), 1_000_000_000)
        for msg in m:
            stamp = msg.header.stamp
            stamp.seconds = sec
            stamp.nanos = nanos
        e.joint_state_msg(self.node.rejected.get(self.cmd_key, 0), out=m[0])
        e.contacts_msg(out=m[1])
        e.imu_msg(out=m[2])
        e.truth_msg(out=m[3])
        e.clock_msg(lockstep, self._rtf, out=m[4])

    def publish(self, lockstep: bool) -> None:
        """The tick's state, truth and clock, in that order: put here, or (real time) by
        the I/O thread, which puts every tick's messages in order."""
        e = self.engine
        sender = self._sender
        if sender is not None and sender.is_alive():
            sender.submit(lambda m: self._fill(m, lockstep))
        else:
            self._fill(self._msgs, lockstep)
            for pub, msg in zip(self._all_pubs, self._msgs, strict=True):
                pub.put(msg)
        if self.camera and e.time >= self._next_frame - 1e-9:
            self._next_frame = e.time + 1.0 / self.cfg.camera_rate
            self.camera.offer(e.d.qpos, e.time)

    def _start_camera(self) -> None:
        from services.sim.sensors import Camera

        pub = self.node.publisher(keys.CAMERA_IMAGE)

        def on_frame(jpeg: bytes, t: float) -> None:
            msg = CompressedImage(frame_id="camera", format="jpeg", data=jpeg)
            msg.timestamp.FromNanoseconds(int(round(t * 1e9)))
            pub.put(msg)

        self.camera = Camera(self.engine.m, self.cfg.camera_width, self.cfg.camera_height,
                             self.cfg.jpeg_quality, on_frame)

    def _check_physics(self) -> None:
        n = self.engine.instabilities
        if n != self._instabilities:
            self._instabilities = n
            log.error("physics diverged (%d times): MuJoCo reset the robot's state; the "
                      "timestep or the scenario needs a look", n)
            self.node.set_health(Health.STATE_DEGRADED, f"physics diverged {n} times")

    def _update_rtf(self) -> None:
        now = time.monotonic()
        t0, s0 = self._rtf_mark
        if now - t0 >= 1.0:
            self._rtf = (self.engine.time - s0) / (now - t0)
            self._rtf_mark = (now, self.engine.time)

    def _done(self) -> bool:
        return self.node.stopping or (self.cfg.duration > 0 and
                                      self.engine.time >= self.cfg.duration - 1e-9)

    # -------------------------------------------------------------------- loops
    def run_realtime(self) -> None:
        self.node.ready()
        # Zenoh puts release the GIL and wait to get it back (from the Zenoh threads
        # decoding commands, from the peer sharing the cores): off the physics thread.
        if not self.cfg.io_thread:
            self._realtime_loop()
            return
        self._sender = _Sender(self._all_pubs)
        self._sender.start()
        try:
            self._realtime_loop()
        finally:
            self._sender.close()

    def _realtime_loop(self) -> None:
        e = self.engine
        next_wall = time.monotonic()
        while not self._done():
            self.publish(lockstep=False)
            while True:
                try:
                    self._apply(self.commands.get_nowait())
                except queue.Empty:
                    break
            e.step()
            self._check_physics()
            self._update_rtf()
            next_wall += e.period / self.cfg.realtime_factor
            delay = next_wall - time.monotonic()
            if delay < -0.25:           # far behind (a stall): re-anchor, no catch-up burst
                next_wall = time.monotonic()
            elif delay > 0 and self.node.sleep(delay):
                break
        self.publish(lockstep=False)    # the final state, at the end time

    def _wait_for_tick(self, k: int):
        """The command answering tick k, or None after the timeout (see module doc)."""
        started = self.answered
        deadline = time.monotonic() + self.cfg.lockstep_timeout
        resend = time.monotonic() + self.cfg.lockstep_resend
        while not self.node.stopping:
            now = time.monotonic()
            limit = min(deadline, resend) if started else resend
            try:
                cmd = self.commands.get(timeout=max(0.0, min(limit - now, 0.1)))
            except queue.Empty:
                now = time.monotonic()
                if started and now >= deadline:
                    self.timeouts += 1
                    log.warning("lockstep: no command for tick %d within %.2f s; holding the "
                                "previous targets (%d timeouts)", k, self.cfg.lockstep_timeout,
                                self.timeouts)
                    return None
                if now >= resend:
                    # Republish the same tick: a gait that came up late (or missed a
                    # message) answers it; answers to a tick already done are stale.
                    self.publish(lockstep=True)
                    self.resent += 1
                    resend = now + self.cfg.lockstep_resend
                continue
            if cmd.tick == k:
                self.answered = True
                return cmd
            self.stale += 1
        return None

    def run_lockstep(self) -> None:
        e = self.engine
        self.node.ready()
        while not self._done():
            self.publish(lockstep=True)
            cmd = self._wait_for_tick(e.tick)
            if self.node.stopping:
                break
            if cmd is not None:
                self._apply(cmd)
            e.step()
            self._check_physics()
            self._update_rtf()
        if not self.node.stopping:
            self.publish(lockstep=True)

    def close(self) -> None:
        if self.camera:
            self.camera.close()


def _route_mujoco_warnings() -> None:
    """MuJoCo's warnings into the log (it would print them and append to MUJOCO_LOG.TXT
    in the working directory)."""
    import mujoco

    mujoco.set_mju_user_warning(lambda text: log.warning("mujoco: %s", text.strip()))


def main(cfg: SimConfig, opts: NodeOptions) -> int:
    _route_mujoco_warnings()
    try:
        scenario = scenario_of(cfg)
    except ScenarioError as exc:
        print(f"ragno sim: bad scenario: {exc}", file=sys.stderr)
        return 2
    with Node("sim", opts, params=cfg) as node:
        svc = SimService(node, cfg, scenario)
        log.info("sim: scenario %r (%s terrain), %s, control %.0f Hz, physics %.1f ms, "
                 "%d substeps", scenario.name, scenario.terrain.kind,
                 "lockstep" if cfg.lockstep else f"real time x{cfg.realtime_factor:g}",
                 cfg.control_rate, cfg.timestep * 1000, svc.engine.substeps)
        try:
            if cfg.lockstep:
                svc.run_lockstep()
            else:
                svc.run_realtime()
        finally:
            svc.close()
            log.info("sim: stopped at t=%.3f s (tick %d); %d commands applied, %d rejected, "
                     "%d stale, %d lockstep timeouts", svc.engine.time, svc.engine.tick,
                     svc.engine.commands_applied, svc.rejected(), svc.stale, svc.timeouts)
    return 0


def register(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser, SimConfig)
    add_node_args(parser)


def run(args: argparse.Namespace) -> int:
    return run_main(lambda: main(config_from_args(SimConfig, "sim", args),
                                 node_options_from_args(args)))


if __name__ == "__main__":
    _p = argparse.ArgumentParser(prog="sim", description=__doc__.splitlines()[0])
    register(_p)
    sys.exit(run(_p.parse_args()))
