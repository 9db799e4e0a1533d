"""The sim on the network: publishers, stats, live params; the tick loop in its process or here.

In real time the loop runs in the physics process (services/sim/worker.py): this side
starts it, sends it the settings, the validated commands and live parameters, and turns
what it sends back (services/sim/channel.py) into the tick's five messages, camera frames,
health stats and log records. In lockstep (or with `--no-physics-process`) the loop runs
here, on the Node (`own_process`).
"""

from __future__ import annotations

import json
import logging
import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np
from ragno.services.sim import channel as ch
from ragno.services.sim.channel import Channel
from ragno.services.sim.parties import ACK
from ragno.services.sim.settings import LIVE, SimSettings, engine_params

from ragno import REPO
from ragno.config import ConfigError, Settings
from ragno.msgs import CompressedImage, Health, keys
from ragno.msgs.stamps import stamp_s
from ragno.runtime.node import Node
from ragno.scenario import Scenario
from ragno.twin import state

log = logging.getLogger("ragno.sim")
STATE_KEYS = (keys.STATE_JOINTS, keys.STATE_CONTACTS, keys.STATE_IMU, keys.TRUTH_POSE)
STATS = (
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
    "party_timeouts",
)
RELAY_POLL_S = 0.2  # the relay looks at the stop flag and the process this often
EXIT_WAIT_S = 10.0  # for the physics process to end after END, STOP or a closed socket


class NodePort:
    """The loop's Port on the Node itself (`--no-physics-process`, and the benchmark)."""

    def __init__(self, svc: SimService):
        self.svc, self._node = svc, svc.node
        self.inbox = svc.node.inbox(keys.CMD_JOINTS)
        self.ack_inbox = svc.node.inbox(keys.LOCKSTEP_ACK) if svc.cfg.lockstep_parties else None

    @property
    def gait_alive(self) -> bool:
        return self.svc.gait_alive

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

    def wait_acks(self, timeout: float) -> list:
        if self.ack_inbox is None:
            return []
        first = self.ack_inbox.get(timeout)
        msgs = ([first] if first is not None else []) + self.ack_inbox.drain()
        return [(m.party, stamp_s(m), m.until, m.sent) for m in msgs]

    def image(self, jpeg: bytes, sim_time: float) -> None:
        self.svc.put_image(jpeg, sim_time)

    def stats(self, figures: dict) -> None:
        self.svc.on_figures(figures)


class SimService:
    """The sim's Node side (module doc). `run()` until the loop ends; its exit status."""

    def __init__(self, node: Node, cfg: SimSettings, scenario: Scenario):
        self.node, self.cfg, self.scenario = node, cfg, scenario
        self.sim_time = 0.0
        self.figures: dict = {}
        self.loop = None  # the SimLoop, when it runs in this process
        self.proc: subprocess.Popen | None = None
        self.chan: Channel | None = None
        self._seq = 0  # header.seq of the tick's five messages
        self.gait_alive = False  # lockstep: the gait's liveliness token (_on_gait)
        self._gait_lock = threading.Lock()  # its state reaches the physics in order
        self._configured = False  # the physics process has its settings: it may be told
        self.run_wall = 0.0  # wall s from the first tick to the end (benchmark)
        node.set_clock(lambda: self.sim_time)
        # put_state writes the wire bytes itself (ragno/twin/state.py; tests check them
        # against protobuf and the codec); receivers validate every message.
        self.pubs = (
            *(node.publisher(k, validate=False) for k in STATE_KEYS),
            node.publisher(keys.SIM_CLOCK, validate=False),
        )
        self.image_pub = node.publisher(keys.CAMERA_IMAGE) if cfg.camera else None
        self.cmd_key = keys.CMD_JOINTS.expr(node.robot)
        for name in STATS:
            node.add_stat(name, lambda name=name: float(self.figures.get(name, 0.0)))
        node.add_stat("commands_rejected", self.rejected)
        node.on_params(self._on_params)
        if cfg.lockstep:
            node.watch_alive("gait", self._on_gait)

    # ------------------------------------------------------------------ outputs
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
        """A tick's state vector as its five messages (one header for all): first what the
        gait's tick waits for, the joints, switches and IMU, then the clock that flushes
        them; the truth pose (no tick waits for it) after them, built while the gait
        ticks."""
        self._seq += 1
        self.sim_time = float(vec[state.TIME])
        h = state.header_field(state.header_for(vec, self._seq))
        joints, contacts, imu, pose, clock = self.pubs
        joints.put_bytes(state.joints(vec, h, self.node.rejected.get(self.cmd_key, 0)))
        contacts.put_bytes(state.contacts(vec, h))
        imu.put_bytes(state.imu(vec, h))
        clock.put_bytes(state.clock(vec, h))
        pose.put_bytes(state.pose(vec, h))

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
            self._send(ch.PARAMS + json.dumps(new.to_dict()).encode())

    # ------------------------------------------------------------------ running
    def run(self) -> int:
        """The loop in the physics process (or here, without one); the exit status."""
        if self.own_process(self.cfg):
            return self.run_process()
        self.run_here()
        return 0

    @staticmethod
    def own_process(cfg: SimSettings) -> bool:
        """Whether the loop runs in a physics process of its own (`physics_process`; unset:
        by the time mode). Real time: its own, so that the I/O (Zenoh's callbacks, the
        puts) never takes the GIL from a physics step. Lockstep: this one, since a tick's
        parts run one after the other there (nothing but this process's own loop wants
        the GIL during a step) and the process's two socket hops a tick are what it
        would add (measured, docs/timing.md)."""
        if cfg.physics_process is None:
            return not cfg.lockstep
        return cfg.physics_process

    def run_here(self) -> None:
        from ragno.services.sim.loop import SimLoop, load_substeps

        from ragno.twin.engine import SimEngine

        loading = load_substeps()
        engine = SimEngine(self.scenario, engine_params(self.cfg))
        for note in engine.sm.terrain.notes:
            log.info("terrain: %s", note)
        self.loop = SimLoop(engine, self.cfg, NodePort(self))
        self.loop.loading = loading
        self.node.ready()
        t0 = time.perf_counter()
        self.loop.run()
        self.run_wall = time.perf_counter() - t0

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
        with self._gait_lock:
            self._send(ch.CONFIG + json.dumps(cfg).encode())
            self._configured = True
            if self.gait_alive:  # seen before the physics process was there
                self._send(ch.GAIT + b"\x01")
        self.node.subscribe(keys.CMD_JOINTS, self._on_command)
        if self.cfg.lockstep and self.cfg.lockstep_parties:
            self.node.subscribe(keys.LOCKSTEP_ACK, self._on_ack)
        try:
            return self._relay()
        finally:
            self.chan.close()
            self._reap()

    def _send(self, data: bytes) -> None:
        try:
            self.chan.send(data)
        except OSError:
            pass  # it is gone; the relay loop reports it

    def _on_command(self, msg) -> None:
        self._send(ch.COMMAND + msg.SerializeToString())

    def _on_gait(self, alive: bool) -> None:
        """The gait came or went: a lockstep loop waits for a live gait however long its
        tick takes (loop.py), and goes on without a dead one after lockstep_timeout."""
        with self._gait_lock:
            self.gait_alive = alive
            if self._configured:
                self._send(ch.GAIT + (b"\x01" if alive else b"\x00"))

    def _on_ack(self, msg) -> None:
        self._send(ch.ACK + ACK.pack(stamp_s(msg), msg.until, msg.sent) + msg.party.encode())

    def _relay(self) -> int:
        """What the physics process sends, until its END (0) or its death (1)."""
        stop_sent = False
        first_tick = None
        while True:
            if self.node.stopping and not stop_sent:
                self._send(ch.STOP)
                stop_sent = True
            try:
                batch = self.chan.receive(RELAY_POLL_S)
            except (EOFError, OSError):
                break
            if not batch and self.proc.poll() is not None:
                break
            for msg in batch:
                kind = msg[:1]
                if kind == ch.TICK and first_tick is None:
                    first_tick = time.perf_counter()
                if kind == ch.END:
                    self.run_wall = time.perf_counter() - (first_tick or time.perf_counter())
                    return 0
                self._handle(kind, msg)
        code = self.proc.wait(timeout=EXIT_WAIT_S)
        log.error("sim: the physics process ended without finishing (exit status %s)", code)
        return 1

    def _handle(self, kind: bytes, msg: bytes) -> None:
        if kind == ch.TICK:
            self.put_state(np.frombuffer(msg, np.float64, state.SIZE, 1))
        elif kind == ch.FIGURES:
            self.on_figures(json.loads(msg[1:]))
        elif kind == ch.IMAGE:
            (t,) = ch.IMAGE_TIME.unpack_from(msg, 1)
            self.put_image(msg[1 + ch.IMAGE_TIME.size :], t)
        elif kind == ch.LOG:
            log.log(msg[1], "%s", msg[2:].decode(errors="replace"))
        elif kind == ch.READY:
            self.node.ready()
        else:
            log.warning(
                "sim: unknown message kind %r from the physics process (%d bytes): ignored",
                kind,
                len(msg),
            )

    def _reap(self) -> None:
        try:
            self.proc.wait(timeout=EXIT_WAIT_S)
        except subprocess.TimeoutExpired:
            log.error("sim: the physics process did not stop; killing it")
            self.proc.kill()
            self.proc.wait()
