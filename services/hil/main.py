"""The hil service: the real firmware in simavr drives the MuJoCo robot; the bridge talks to it over a pty.

Processes (docs/hil.md):

    gait --cmd/joints--> bridge --pty--> hil-harness (1x ATmega128 + 6x ATmega8, simavr)
                           ^                 |  pulse widths      ^ pots, switches,
                           |                 v                    | accel, gyro (mV)
    gait <--state/*------ bridge           this service: MuJoCo physics (ragno.twin.engine)
                                             --> truth/pose, sim/clock

The harness is a child process on a line protocol (services/hil/harness.py). Every sync
period (10 ms of simulated time) this service sends it the sensor voltages of the
physics state at the period's start, steps the physics through the same period with the
servo targets measured on the leg pins at its start (both run at once, on two cores),
then reads the pulses at the period's end. The robot contract's state/* come from the
firmware through the bridge, exactly as on the robot; this service publishes what only
a simulator knows: truth/pose and sim/clock (the stack's clock is the harness's
simulated time). Lockstep: at every control tick the clock is published and the next
period starts only once the gait service answered that tick (as `ragno sim --lockstep`).
Real time: the harness is paced to at most `realtime_factor` x the wall clock.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # must precede `import mujoco`

import logging  # noqa: E402
import queue  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from ragno.services.hil import harness as hh  # noqa: E402
from ragno.services.hil import signals  # noqa: E402

from ragno.config import Settings, param  # noqa: E402
from ragno.msgs import Clock, Health, keys  # noqa: E402
from ragno.runtime.node import Node, NodeOptions  # noqa: E402
from ragno.runtime.service import entry  # noqa: E402

log = logging.getLogger("ragno.hil")


@dataclass
class HilSettings(Settings):
    scenario: str = param("", help="scenario file (docs/scenarios.md); empty: flat ground")
    lockstep: bool = param(False, help="advance a tick only when the gait answered it")
    duration: float = param(
        0.0, min=0.0, max=1e7, help="stop after this much simulated time, s (0: until stopped)"
    )
    control_rate: float = param(
        50.0, min=5.0, max=500.0, help="sim/clock and truth/pose rate; lockstep tick rate, Hz"
    )
    sync_ms: float = param(
        2.0, min=1.0, max=100.0, help="harness <-> physics exchange period (simulated ms)"
    )
    quantum_us: int = param(5, min=1, max=50, help="lockstep quantum of the seven cores, us")
    timestep: float = param(0.002, min=0.0002, max=0.01, help="physics step, s")
    realtime_factor: float = param(
        1.0,
        min=0.0,
        max=1000.0,
        help="real-time mode: at most this many simulated s per wall s (0: as fast as it goes)",
    )
    lockstep_timeout: float = param(
        2.0, min=0.01, max=3600.0, help="lockstep: wall s to wait for a tick's command"
    )
    lockstep_resend: float = param(
        0.5, min=0.01, max=60.0, help="lockstep: republish the first tick this often (wall s)"
    )
    lockstep_repeat: float = param(
        0.1, min=0.01, max=60.0, help="lockstep: republish an unanswered clock this often (wall s)"
    )
    run_dir: str = param(
        "",
        help="folder of this run: the pty link DIR/tty and the harness "
        "log (empty: /tmp/ragno-hil-<robot>)",
    )
    master_elf: str = param("", help="ATmega128 image (empty: firmware/build/master.elf)")
    leg_elf: str = param("", help="ATmega8 image (empty: firmware/build/leg.elf)")
    board: str = param("", help="board file: pins and ADC channels (empty: hil/board.conf)")
    build: bool = param(True, help="make -C hil and the firmware images first")
    bridge: bool = param(
        True,
        help="run `ragno bridge --device DIR/tty` as a child, so the "
        "robot contract (state/*, cmd/joints) is served over the pty "
        "(--no-bridge: a separate bridge service opens the pty)",
    )
    bridge_poll_hz: float = param(
        50.0, min=1.0, max=500.0, help="the child bridge's STATE_REQUEST rate (wall Hz)"
    )
    bridge_timeout_ms: float = param(
        500.0,
        min=10.0,
        max=5000.0,
        help="the child bridge's reply timeout (wall ms): the "
        "simulated link is slower than real time and pauses",
    )
    boot_wait_s: float = param(
        30.0,
        min=0.0,
        max=600.0,
        help="power-on: run the firmware (physics still) until the "
        "bridge has configured it, at most this long (wall s; 0: no "
        "wait); sim time starts after it",
    )
    noise: bool = param(True, help="accelerometer and gyro noise (as the sim)")
    seed: int = param(0, min=0, help="noise seed (0: the scenario's seed)")


class Coupling:
    """The physics (a SimEngine) and the harness, stepped one sync period at a time.

    Usable without a network (tests, benchmarks): `start()`, then `step()` per period.
    """

    def __init__(self, cfg: HilSettings, scenario, robot: str = keys.ROBOT_DEFAULT):
        from ragno.twin.engine import EngineParams, SimEngine
        from ragno.twin.sensors import SensorParams

        self.cfg = cfg
        self.sync_s = cfg.sync_ms / 1000.0
        params = EngineParams(
            timestep=cfg.timestep,
            control_rate=1.0 / self.sync_s,
            seed=cfg.seed,
            sensors=SensorParams(noise=cfg.noise),
        )
        self.engine = SimEngine(scenario, params)
        given = cfg.run_dir or os.environ.get("RAGNO_HIL_DIR", "")
        run_dir = Path(given or f"/tmp/ragno-hil-{robot}")
        self._auto_dir = run_dir if not given else None
        self.harness = hh.Harness(
            master_elf=cfg.master_elf or hh.MASTER_ELF,
            leg_elf=cfg.leg_elf or hh.LEG_ELF,
            board=cfg.board or hh.BOARD,
            run_dir=run_dir,
            quantum_us=cfg.quantum_us,
            sync_us=int(round(cfg.sync_ms * 1000)),
            max_speed=0.0 if cfg.lockstep else cfg.realtime_factor,
        )
        self.report: hh.Report | None = None
        self.boot_t = 0.0  # harness time at sim time 0
        self.pulsed = np.zeros(18, dtype=bool)  # servo has had a pulse since boot
        self.wall0 = time.monotonic()

    @property
    def pty(self) -> str:
        return self.harness.pty

    def start(self) -> hh.Report:
        self.report = self.harness.start()
        self.wall0 = time.monotonic()
        return self.report

    def inputs(self) -> hh.Inputs:
        """Sensor voltages of the physics state now."""
        e = self.engine
        imu = e.imu_msg()
        ax, ay = signals.accel_mv(imu.accel_x, imu.accel_y)
        return hh.Inputs(
            pots_mv=signals.pots_mv(e.joint_angles()),
            switches=e.switches.closed.tolist(),
            accel_x_mv=ax,
            accel_y_mv=ay,
            gyro_mv=signals.gyro_mv(imu.gyro_z),
        )

    def _drive(self, widths_us: np.ndarray) -> None:
        """The pulses on the leg pins become the servos' targets (each pulse is a refresh).

        A servo that never had a pulse holds the start pose (as the sim before its first
        command); one whose pulses stopped goes limp (the engine's per-servo enable).
        """
        q, on = signals.pulses_to_angles(widths_us)
        self.pulsed |= on
        self.engine.set_servo_targets(q, on | ~self.pulsed)

    def boot_step(self) -> hh.Report:
        """One sync period of firmware with the physics still (the robot standing as it was
        put down); sim time (the engine's) does not advance."""
        self.report = self.harness.step(self.inputs())
        self.boot_t = self.report.t
        return self.report

    def step(self) -> hh.Report:
        """One sync period: the firmware and the physics side by side."""
        self.harness.send(self.inputs())
        self._drive(self.report.widths_us)
        self.engine.step()
        self.report = self.harness.receive()
        drift = abs(self.report.t - self.boot_t - self.engine.time)
        if drift > 1e-6:
            raise hh.HarnessError(
                f"harness at {self.report.t:.6f} s (booted "
                f"{self.boot_t:.3f} s), physics at {self.engine.time:.6f} s"
            )
        return self.report

    def rtf(self) -> float:
        wall = time.monotonic() - self.wall0
        return self.engine.time / wall if wall > 0 else 0.0

    def close(self) -> dict[str, str]:
        """Stop the harness; the default run folder goes too (a given one stays)."""
        bye = self.harness.close()
        if self._auto_dir is not None:
            shutil.rmtree(self._auto_dir, ignore_errors=True)
        return bye


class HilService:
    """The coupling on the network: truth/pose and sim/clock out, lockstep on cmd/joints."""

    def __init__(self, node: Node, cfg: HilSettings, scenario):
        self.node, self.cfg = node, cfg
        self.c = Coupling(cfg, scenario, node.robot)
        node.set_clock(lambda: self.c.engine.time)
        self.truth_pub = node.publisher(keys.TRUTH_POSE)
        self.clock_pub = node.publisher(keys.SIM_CLOCK)
        self.commands: queue.Queue = queue.Queue(maxsize=10000)
        if cfg.lockstep:
            node.subscribe(keys.CMD_JOINTS, self._on_command)
        self.bridge_ok = False
        node.subscribe(keys.HEALTH, self._on_bridge_health, service="bridge")
        self.tick = 1
        self.per_tick = max(1, int(round(1.0 / cfg.control_rate / self.c.sync_s)))
        self.answered = False
        self.timeouts = self.stale = self.resent = 0
        self.wait_s = 0.0  # wall time spent waiting for the gait (lockstep)
        for name, fn in (
            ("rtf", self.c.rtf),
            ("tick", lambda: self.tick),
            ("sim_time", lambda: self.c.engine.time),
            ("lockstep_timeouts", lambda: self.timeouts),
            ("lockstep_resent", lambda: self.resent),
            ("firmware_halted", lambda: self.c.report.halted if self.c.report else 0),
            ("uart_rx_bytes", lambda: self._extra("rxb")),
            ("uart_tx_bytes", lambda: self._extra("txb")),
            ("spi_bytes", lambda: self._extra("spi")),
        ):
            node.add_stat(name, fn)

    def _extra(self, key: str) -> float:
        r = self.c.report
        return float(r.extra.get(key, 0)) if r else 0.0

    def _on_bridge_health(self, msg) -> None:
        self.bridge_ok = msg.stats.get("config_ok", 0.0) > 0.5

    def boot(self) -> None:
        """Power-on: the firmware runs, the physics waits, until the bridge configured it."""
        c, limit = self.c, self.cfg.boot_wait_s
        if limit <= 0:
            return
        end = time.monotonic() + limit
        while not self.bridge_ok and not self.node.stopping and time.monotonic() < end:
            c.boot_step()
        if self.bridge_ok:
            log.info(
                "hil: the bridge configured the firmware after %.3f s of firmware time; "
                "sim time starts",
                c.boot_t,
            )
        else:
            log.warning("hil: no configured bridge after %.0f s; starting anyway", limit)

    def _on_command(self, msg) -> None:
        try:
            self.commands.put_nowait(msg)
        except queue.Full:
            pass

    def _clock_msg(self) -> Clock:
        return Clock(
            sim_time=self.c.engine.time,
            tick=self.tick,
            lockstep=self.cfg.lockstep,
            rtf=self.c.rtf(),
        )

    def publish(self) -> None:
        self.truth_pub.put(self.c.engine.truth_msg())
        self.clock_pub.put(self._clock_msg())

    def _wait_for_tick(self, k: int) -> None:
        """Until the gait's command for tick k arrives (or the timeout). The clock goes out
        again every `lockstep_repeat` s meanwhile: it is a drop-on-congestion key, and the
        gait answers a repeated tick with the same command without stepping."""
        started = self.answered
        now = time.monotonic()
        deadline = now + self.cfg.lockstep_timeout
        every = self.cfg.lockstep_repeat if started else self.cfg.lockstep_resend
        resend = now + every
        while not self.node.stopping:
            now = time.monotonic()
            try:
                cmd = self.commands.get(timeout=max(0.0, min(resend - now, 0.05)))
            except queue.Empty:
                now = time.monotonic()
                if started and now >= deadline:
                    self.timeouts += 1
                    log.warning(
                        "lockstep: no command for tick %d within %.2f s (%d timeouts)",
                        k,
                        self.cfg.lockstep_timeout,
                        self.timeouts,
                    )
                    return
                if now >= resend:
                    self.resent += 1
                    if started:
                        self.clock_pub.put(self._clock_msg())
                    else:
                        self.publish()
                    resend = now + every
                continue
            if cmd.tick == k:
                self.answered = True
                return
            self.stale += 1

    def run(self) -> None:
        """The loop (the coupling is started: `self.c.start()`)."""
        c = self.c
        log.info(
            "hil: firmware on %s (pty %s), sync %.1f ms, quantum %d us, %s",
            c.pty,
            c.harness.hello.get("pty"),
            self.cfg.sync_ms,
            self.cfg.quantum_us,
            "lockstep" if self.cfg.lockstep else f"real time x{self.cfg.realtime_factor:g}",
        )
        self.node.ready()
        self.boot()
        c.wall0 = time.monotonic()
        n = 0
        while not self.node.stopping:
            if n % self.per_tick == 0:
                self.publish()
                if self.cfg.lockstep:
                    t0 = time.monotonic()
                    self._wait_for_tick(self.tick)
                    self.wait_s += time.monotonic() - t0
                self.tick += 1
            if self.cfg.duration and c.engine.time >= self.cfg.duration - 1e-9:
                break
            rep = c.step()
            n += 1
            if rep.halted:
                self.node.set_health(Health.STATE_ERROR, f"firmware halted (0x{rep.halted:02x})")
        self.publish()


def start_bridge(pty: str, cfg: HilSettings) -> subprocess.Popen:
    """`ragno bridge` on the harness's pty, in this environment (robot, router)."""
    exe = Path(sys.executable).with_name("ragno")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "ragno.cli"]
    cmd += [
        "bridge",
        "--device",
        pty,
        "--poll-rate-hz",
        f"{cfg.bridge_poll_hz:g}",
        "--timeout-ms",
        f"{cfg.bridge_timeout_ms:g}",
        "--silent-after",
        "5",
    ]
    log.info("hil: starting %s", " ".join(cmd))
    return subprocess.Popen(cmd)


def stop_bridge(p: subprocess.Popen | None, c: Coupling, grace: float = 2.0) -> None:
    """SIGTERM the bridge and keep the firmware running while it says goodbye (it sends
    HOLD and waits for the ACK), then kill it if it is still there."""
    if p is None:
        return
    if p.poll() is None:
        p.terminate()
    end = time.monotonic() + grace
    while p.poll() is None and time.monotonic() < end:
        try:
            c.step()
        except hh.HarnessError:
            break
    if p.poll() is None:
        p.kill()
    p.wait()


def main(cfg: HilSettings, opts: NodeOptions) -> int:
    from ragno.services.sim.main import DEFAULT_SCENARIO

    from ragno.scenario import ScenarioError, load_scenario, parse_scenario

    try:
        scenario = (
            load_scenario(cfg.scenario)
            if cfg.scenario
            else parse_scenario(DEFAULT_SCENARIO, "<built-in flat>")
        )
    except ScenarioError as exc:
        print(f"ragno hil: bad scenario: {exc}", file=sys.stderr)
        return 2
    if cfg.build:
        try:
            hh.build(firmware=not (cfg.master_elf and cfg.leg_elf))
        except hh.HarnessError as exc:
            print(f"ragno hil: {exc}", file=sys.stderr)
            return 2
    with Node("hil", opts, params=cfg) as node:
        svc = HilService(node, cfg, scenario)
        bridge = None
        try:
            svc.c.start()
            if cfg.bridge:
                bridge = start_bridge(svc.c.pty, cfg)
            svc.run()
        except hh.HarnessError as exc:
            if node.stopping:
                return 0
            log.error("hil: %s", exc)
            return 1
        finally:
            stop_bridge(bridge, svc.c)
            bye = svc.c.close()
            log.info(
                "hil: stopped at t=%.3f s (%.1f s wall waiting for the gait, %d clocks "
                "resent, %d timeouts); harness %s",
                svc.c.engine.time,
                svc.wait_s,
                svc.resent,
                svc.timeouts,
                " ".join(f"{k}={v}" for k, v in bye.items()),
            )
    return 0


register, run = entry("hil", HilSettings, main)
