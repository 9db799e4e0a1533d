"""The hil coupling on the network: truth/pose and sim/clock out, lockstep, the child bridge."""

from __future__ import annotations

import logging
import queue
import signal
import subprocess
import sys
import time
from pathlib import Path

from ragno.services.hil import harness as hh
from ragno.services.hil.coupling import Coupling
from ragno.services.hil.settings import HilSettings

from ragno.config import ConfigError
from ragno.msgs import Clock, Health, keys
from ragno.runtime.lifeline import tied_to_this_process
from ragno.runtime.node import Node
from ragno.scenario import Scenario
from ragno.twin.engine import EPS

log = logging.getLogger("ragno.hil")
COMMAND_QUEUE = 10000  # lockstep commands waiting to be looked at; more are dropped
POLL_S = 0.05  # lockstep: the longest wait for a command before looking at the clock
BRIDGE_SILENT_AFTER = "5"  # the child bridge's --silent-after (s)
BRIDGE_STOP_GRACE_S = 2.0  # the bridge's goodbye (HOLD, ACK) before it is killed


class HilService:
    """The coupling on the network. Lockstep: at every control tick the clock goes out and
    the next period starts only once the gait service answered that tick (as `ragno sim
    --lockstep`). Real time: the harness is paced to at most `realtime_factor` x the wall
    clock."""

    def __init__(self, node: Node, cfg: HilSettings, scenario: Scenario):
        self.node, self.cfg = node, cfg
        self.c = Coupling(cfg, scenario, node.robot)
        node.set_clock(lambda: self.c.engine.time)
        self.truth_pub = node.publisher(keys.TRUTH_POSE)
        self.clock_pub = node.publisher(keys.SIM_CLOCK)
        self.commands: queue.Queue = queue.Queue(maxsize=COMMAND_QUEUE)
        self.gait_alive = False  # lockstep: the gait's liveliness token answers (_on_gait)
        if cfg.lockstep:
            node.subscribe(keys.CMD_JOINTS, self._on_command)
            node.watch_alive("gait", self._on_gait)
        self.bridge_ok = False
        node.subscribe(keys.HEALTH, self._on_bridge_health, service="bridge")
        self.tick = 1
        self.per_tick = max(1, int(round(1.0 / cfg.control_rate / self.c.sync_s)))
        self.answered = False
        self.timeouts = self.resent = 0
        self.wait_s = 0.0  # wall time spent waiting for the gait (lockstep)
        self.link_up = True  # the harness starts plugged; the loop applies the setting
        self.link_drops = 0
        node.on_params(self._on_params)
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
            ("serial_link_up", lambda: float(self.link_up)),
            ("serial_link_drops", lambda: self.link_drops),
        ):
            node.add_stat(name, fn)

    def _extra(self, key: str) -> float:
        r = self.c.report
        return float(r.extra.get(key, 0)) if r else 0.0

    def _on_bridge_health(self, msg) -> None:
        self.bridge_ok = msg.stats.get("config_ok", 0.0) > 0.5

    def _on_params(self, new: HilSettings) -> None:
        """Only the serial-link fault changes while running; the rest needs a restart."""
        fixed = [
            k
            for k, v in new.to_dict().items()
            if k != "serial_link_down" and getattr(self.cfg, k) != v
        ]
        if fixed:
            raise ConfigError(
                f"{', '.join(fixed)} cannot change while hil runs: restart it with the new "
                "value (serial_link_down can)"
            )
        self.cfg = new

    def _serial_fault(self) -> None:
        """The cable pulled or put back when serial_link_down changed (at a step boundary)."""
        up = not self.cfg.serial_link_down
        if up != self.link_up:
            self.c.harness.serial_link(up)
            self.link_up = up
            self.link_drops += not up
            log.warning("hil: serial cable %s", "back in" if up else "pulled")

    def _on_gait(self, alive: bool) -> None:
        self.gait_alive = alive

    def _on_command(self, msg) -> None:
        try:
            self.commands.put_nowait(msg)
        except queue.Full:
            pass

    # ------------------------------------------------------------------ outputs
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

    # ------------------------------------------------------------------ running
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

    def _wait_for_tick(self, k: int) -> None:
        """Until the gait's command for tick k arrives (or the timeout). The clock goes out
        again meanwhile (every `lockstep_resend` s until the gait's first answer, then every
        `lockstep_repeat` s): a gait that came up late or missed it answers the repeat, and
        it answers a repeated tick with the same command without stepping. A gait whose
        liveliness token still answers is only slow (a climb's search, a loaded host) and is
        waited for, so that the run stays the same run; the timeout counts once it is gone."""
        started, waited = self.answered, 0.0
        now = time.monotonic()
        deadline = now + self.cfg.lockstep_timeout
        every = self.cfg.lockstep_repeat if started else self.cfg.lockstep_resend
        resend = now + every
        while not self.node.stopping:
            if not started:
                # Until the gait's first answer the firmware runs on (about the wall's
                # pace), the physics still, as at power-on: the bridge's polls are
                # answered, so the state of this first tick reaches the gait, and the
                # bridge sees no silent robot (a stall here made it re-check the
                # firmware's configuration and refuse references for seconds).
                self.c.boot_step()
            now = time.monotonic()
            wait = min(resend - now, POLL_S if started else self.c.sync_s)
            try:
                cmd = self.commands.get(timeout=max(0.0, wait))
            except queue.Empty:
                now = time.monotonic()
                if started and now >= deadline and self.gait_alive:
                    waited += self.cfg.lockstep_timeout
                    log.info("lockstep: the gait is alive, %.0f s on tick %d: waiting", waited, k)
                    deadline = now + self.cfg.lockstep_timeout
                elif started and now >= deadline:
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

    def _tick(self) -> None:
        """A control tick: publish, and in lockstep wait for the gait's answer."""
        self.publish()
        if self.cfg.lockstep:
            t0 = time.monotonic()
            self._wait_for_tick(self.tick)
            self.wait_s += time.monotonic() - t0
        self.tick += 1

    def run(self) -> None:
        """The loop (the coupling is started: `self.c.start()`)."""
        c = self.c
        log.info(
            "hil: firmware on %s (pty %s), sync %.1f ms, quantum %d us, %s",
            c.pty,
            c.harness.hello.get("pty"),
            self.cfg.sync_ms,
            self.cfg.quantum_us,
            self.cfg.time_mode(),
        )
        self.node.ready()
        self.boot()
        c.wall0 = time.monotonic()
        n = 0
        while not self.node.stopping:
            if n % self.per_tick == 0:
                self._tick()
            if self.cfg.duration and c.engine.time >= self.cfg.duration - EPS:
                break
            self._serial_fault()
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
        BRIDGE_SILENT_AFTER,
        # The stack runs on the harness's simulated time: state/* on it too.
        "--clock",
        "sim",
    ]
    if cfg.bridge_calibration:
        cmd += ["--calibration", cfg.bridge_calibration]
    log.info("hil: starting %s", " ".join(cmd))
    # SIGTERM to the bridge when this service dies however it dies: killed, it never
    # reaches `stop_bridge`, and a bridge left behind would poll a pty that is gone for ever
    return subprocess.Popen(tied_to_this_process(cmd, signal.SIGTERM))


def stop_bridge(
    p: subprocess.Popen | None, c: Coupling, grace: float = BRIDGE_STOP_GRACE_S
) -> None:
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
