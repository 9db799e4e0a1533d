"""The simulator service: Ragno in MuJoCo on a scenario's terrain, the same keys as the robot, real time or lockstep.

The tick loop and the lockstep protocol are in services/sim/loop.py. By default the
physics runs in its own process (services/sim/worker.py) and this one does the network:
it decodes and validates the commands and forwards them, publishes each tick's five
messages, and keeps the Node (parameters, health, liveliness, log). With
`--no-physics-process` the loop runs here, on the Node directly.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen camera; must precede `import mujoco`

import json  # noqa: E402
import logging  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402
from ragno.services.sim.worker import IMAGE_TIME as _IMAGE_TIME  # noqa: E402
from ragno.services.sim.worker import Channel  # noqa: E402

from ragno import REPO  # noqa
from ragno.config import ConfigError, Settings, param  # noqa: E402
from ragno.msgs import CompressedImage, Health, keys  # noqa: E402
from ragno.runtime.node import Node, NodeOptions  # noqa: E402
from ragno.runtime.service import entry  # noqa: E402
from ragno.scenario import Scenario, ScenarioError, load_scenario, parse_scenario  # noqa: E402
from ragno.twin import state  # noqa: E402

log = logging.getLogger("ragno.sim")
logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's start-up chatter
DEFAULT_SCENARIO = "name: flat\ndescription: flat ground, no timeline\nduration: 3600\n"


@dataclass
class SimSettings(Settings):
    scenario: str = param("", help="scenario file (docs/scenarios.md); empty: flat ground")
    lockstep: bool = param(False, help="advance a tick only when the gait answered it")
    duration: float = param(
        0.0, min=0.0, max=1e7, help="stop after this much sim time, s (0: run until stopped)"
    )
    control_rate: float = param(50.0, min=5.0, max=500.0, help="state/command rate, Hz")
    timestep: float = param(0.002, min=0.0002, max=0.01, help="physics step, s")
    solver_iterations: int = param(50, min=1, max=500, help="MuJoCo Newton iterations")
    realtime_factor: float = param(
        1.0, min=0.01, max=1000.0, help="real-time mode: sim seconds per wall second"
    )
    lockstep_timeout: float = param(
        2.0, min=0.01, max=3600.0, help="lockstep: wall s to wait for a tick's command"
    )
    lockstep_resend: float = param(
        0.5, min=0.01, max=60.0, help="lockstep: republish the awaited tick this often (wall s)"
    )
    watchdog_ms: float = param(
        250.0, min=10.0, max=60000.0, help="hold the pose after this long without commands (sim ms)"
    )
    noise: bool = param(True, help="sensor noise (quantisation is always on)")
    seed: int = param(0, min=0, help="noise seed (0: the scenario's seed)")
    gyro_bias: float = param(0.005, min=-1.0, max=1.0, help="yaw-rate gyro bias, rad/s")
    switch_force: float = param(1.0, min=0.01, max=100.0, help="foot switch closes above, N")
    switch_hysteresis: float = param(
        0.4, min=0.0, max=50.0, help="foot switch opens below switch_force minus this, N"
    )
    camera: bool = param(False, help="render the front camera (MUJOCO_GL=egl)")
    camera_width: int = param(320, min=16, max=1920)
    camera_height: int = param(240, min=16, max=1080)
    camera_rate: float = param(10.0, min=0.1, max=60.0, help="frames per sim second")
    jpeg_quality: int = param(80, min=10, max=100)
    physics_process: bool = param(
        True,
        help="run the physics in its own process (off: in this one, sharing its GIL with the I/O)",
    )


# Parameters that may change while running (the rest shape the model: restart).
LIVE = {
    "realtime_factor",
    "lockstep_timeout",
    "lockstep_resend",
    "watchdog_ms",
    "camera_rate",
    "jpeg_quality",
    "duration",
}


def engine_params(cfg: SimSettings):
    from ragno.twin.engine import EngineParams
    from ragno.twin.sensors import SensorParams

    sensors = SensorParams(
        noise=cfg.noise,
        gyro_bias=cfg.gyro_bias,
        switch_close_n=cfg.switch_force,
        switch_open_n=max(0.0, cfg.switch_force - cfg.switch_hysteresis),
    )
    return EngineParams(
        timestep=cfg.timestep,
        control_rate=cfg.control_rate,
        watchdog_s=cfg.watchdog_ms / 1000.0,
        seed=cfg.seed,
        solver_iterations=cfg.solver_iterations,
        sensors=sensors,
        offscreen=(cfg.camera_width, cfg.camera_height),
    )


def scenario_of(cfg: SimSettings) -> Scenario:
    if not cfg.scenario:
        return parse_scenario(DEFAULT_SCENARIO, "<built-in flat>")
    return load_scenario(cfg.scenario)


class NodePort:
    """The loop's Port on the Node itself (`--no-physics-process`, and the benchmark)."""

    def __init__(self, svc: SimService):
        self.svc, self._node = svc, svc.node
        self.inbox = svc.node.inbox(keys.CMD_JOINTS)

    @property
    def stopping(self) -> bool:
        return self._node.stopping

    def publish(self, vec) -> None:
        self.svc.put_state(vec)

    def commands(self) -> list:
        return self.inbox.drain()

    def wait_command(self, timeout: float):
        return self.inbox.get(timeout)

    def sleep(self, seconds: float) -> None:
        self._node.sleep(seconds)

    def image(self, jpeg: bytes, sim_time: float) -> None:
        self.svc.put_image(jpeg, sim_time)

    def stats(self, figures: dict) -> None:
        self.svc.on_figures(figures)


class SimService:
    """The sim on the network: publishers, commands in, figures out; the loop in a
    physics process (default) or here."""

    def __init__(self, node: Node, cfg: SimSettings, scenario: Scenario):
        self.node, self.cfg, self.scenario = node, cfg, scenario
        self.sim_time = 0.0
        self.figures: dict = {}
        self.loop = None  # the SimLoop, when it runs in this process
        self.proc: subprocess.Popen | None = None
        self.chan: Channel | None = None
        self._seq = 0  # header.seq of the tick's five messages
        self.run_wall = 0.0  # wall s from the first tick to the end (benchmark)
        node.set_clock(lambda: self.sim_time)
        state = (keys.STATE_JOINTS, keys.STATE_CONTACTS, keys.STATE_IMU, keys.TRUTH_POSE)
        # put_state writes the wire bytes itself (ragno/twin/state.py; tests check them
        # against protobuf and the codec); receivers validate every message.
        self.pubs = (
            *(node.publisher(k, validate=False) for k in state),
            node.publisher(keys.SIM_CLOCK, validate=False),
        )
        self.image_pub = node.publisher(keys.CAMERA_IMAGE) if cfg.camera else None
        self.cmd_key = keys.CMD_JOINTS.expr(node.robot)
        for name in (
            "rtf",
            "tick",
            "sim_time",
            "commands_applied",
            "commands_stale",
            "lockstep_timeouts",
            "lockstep_resent",
            "supply_current_a",
            "camera_frames",
            "io_us_per_tick",
        ):
            node.add_stat(name, lambda name=name: float(self.figures.get(name, 0.0)))
        node.add_stat("commands_rejected", self.rejected)
        node.on_params(self._on_params)

    def rejected(self) -> int:
        """Commands dropped by the codec (malformed, out of range) plus by the engine."""
        return self.node.rejected.get(self.cmd_key, 0) + int(
            self.figures.get("commands_rejected_engine", 0)
        )

    def on_figures(self, figures: dict) -> None:
        self.figures = figures
        if figures.get("instabilities"):
            self.node.set_health(
                Health.STATE_DEGRADED, f"physics diverged {figures['instabilities']} times"
            )

    def put_state(self, vec) -> None:
        """A tick's state vector as its five messages, in order (one header for all)."""
        self._seq += 1
        self.sim_time = float(vec[state.TIME])
        payloads = state.payloads(
            vec, state.header_for(vec, self._seq), self.node.rejected.get(self.cmd_key, 0)
        )
        for pub, payload in zip(self.pubs, payloads, strict=True):
            pub.put_bytes(payload)

    def put_image(self, jpeg: bytes, sim_time: float) -> None:
        msg = CompressedImage(frame_id="camera", format="jpeg", data=jpeg)
        msg.timestamp.FromNanoseconds(int(round(sim_time * 1e9)))
        self.image_pub.put(msg)

    def _on_params(self, new: Settings) -> None:
        changed = {k for k, v in new.to_dict().items() if getattr(self.cfg, k) != v}
        fixed = changed - LIVE
        if fixed:
            raise ConfigError(
                f"{', '.join(sorted(fixed))} cannot change while running; "
                f"live: {', '.join(sorted(LIVE))}"
            )
        self.cfg = new
        if self.loop is not None:
            self.loop.set_params(new)
        elif self.chan is not None:
            self._send(b"P" + json.dumps(new.to_dict()).encode())

    # ------------------------------------------------------------- in process
    def run_here(self) -> None:
        from ragno.services.sim.loop import SimLoop

        from ragno.twin.engine import SimEngine

        engine = SimEngine(self.scenario, engine_params(self.cfg))
        for note in engine.sm.terrain.notes:
            log.info("terrain: %s", note)
        self.loop = SimLoop(engine, self.cfg, NodePort(self))
        self.node.ready()
        t0 = time.perf_counter()
        self.loop.run()
        self.run_wall = time.perf_counter() - t0

    # ------------------------------------------------------- physics process
    def _send(self, data: bytes) -> None:
        try:
            self.chan.send(data)
        except OSError:
            pass  # it is gone; the relay loop reports it

    def _on_command(self, msg) -> None:
        self._send(b"C" + msg.SerializeToString())

    def run_process(self) -> int:
        """Start the physics process and relay until it ends; its exit status."""
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "ragno.services.sim.worker", "--fd", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),),
            cwd=REPO,
        )
        theirs.close()
        self.chan = Channel(ours)
        cfg = self.cfg.to_dict()
        cfg["scenario"] = os.path.abspath(cfg["scenario"]) if cfg["scenario"] else ""
        self._send(b"G" + json.dumps(cfg).encode())
        self.node.subscribe(keys.CMD_JOINTS, self._on_command)
        try:
            return self._relay()
        finally:
            self.chan.close()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                log.error("sim: the physics process did not stop; killing it")
                self.proc.kill()
                self.proc.wait()

    def _relay(self) -> int:
        chan, node = self.chan, self.node
        quit_sent = False
        first = None
        while True:
            if node.stopping and not quit_sent:
                self._send(b"Q")
                quit_sent = True
            try:
                batch = chan.receive(0.2)
            except (EOFError, OSError):
                break
            if not batch and self.proc.poll() is not None:
                break
            for msg in batch:
                kind = msg[:1]
                if kind == b"T":
                    if first is None:
                        first = time.perf_counter()
                    self.put_state(np.frombuffer(msg, np.float64, state.SIZE, 1))
                elif kind == b"S":
                    self.on_figures(json.loads(msg[1:]))
                elif kind == b"I":
                    (t,) = _IMAGE_TIME.unpack_from(msg, 1)
                    self.put_image(msg[1 + _IMAGE_TIME.size :], t)
                elif kind == b"L":
                    log.log(msg[1], "%s", msg[2:].decode(errors="replace"))
                elif kind == b"H":
                    node.ready()
                elif kind == b"E":
                    self.run_wall = time.perf_counter() - (first or time.perf_counter())
                    return 0
                else:
                    log.warning(
                        "sim: unknown message kind %r from the physics process (%d bytes): ignored",
                        kind,
                        len(msg),
                    )
        code = self.proc.wait(timeout=10)
        log.error("sim: the physics process ended without finishing (exit status %s)", code)
        return 1


def _route_mujoco_warnings() -> None:
    """MuJoCo's warnings into the log (it would print them and append to MUJOCO_LOG.TXT
    in the working directory)."""
    import mujoco

    mujoco.set_mju_user_warning(lambda text: log.warning("mujoco: %s", text.strip()))


def main(cfg: SimSettings, opts: NodeOptions) -> int:
    _route_mujoco_warnings()
    try:
        scenario = scenario_of(cfg)
    except ScenarioError as exc:
        print(f"ragno sim: bad scenario: {exc}", file=sys.stderr)
        return 2
    with Node("sim", opts, params=cfg) as node:
        svc = SimService(node, cfg, scenario)
        log.info(
            "sim: scenario %r (%s terrain), %s, control %.0f Hz, physics %.1f ms%s",
            scenario.name,
            scenario.terrain.kind,
            "lockstep" if cfg.lockstep else f"real time x{cfg.realtime_factor:g}",
            cfg.control_rate,
            cfg.timestep * 1000,
            " in its own process" if cfg.physics_process else "",
        )
        code = 0
        try:
            if cfg.physics_process:
                code = svc.run_process()
            else:
                svc.run_here()
        finally:
            f = svc.figures
            log.info(
                "sim: stopped at t=%.3f s (tick %d); %d commands applied, %d rejected, "
                "%d stale, %d lockstep timeouts",
                f.get("sim_time", 0.0),
                f.get("tick", 0),
                f.get("commands_applied", 0),
                svc.rejected(),
                f.get("commands_stale", 0),
                f.get("lockstep_timeouts", 0),
            )
    return code


register, run = entry("sim", SimSettings, main)
