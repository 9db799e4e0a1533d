"""The simulator's tick loop without Zenoh: real-time pacing and the lockstep protocol, via a Port.

Lockstep protocol (docs/design.md §6; the gait service implements the other side):
  tick k (k = 1, 2, ...; sim time (k-1)/control_rate) the sim publishes, in this order,
  state/joints, state/contacts, state/imu, sim/clock (tick=k, lockstep=true), then
  truth/pose, all stamped with the tick's sim time. It then waits for a
  JointCommand with `tick == k` (others are stale: counted, ignored), applies it and
  advances one control period. While it waits it republishes tick k (same tick, same
  stamps) every `lockstep_resend` s, so a late gait or a lost message costs nothing but
  time; a repeated tick asks for the answer again. Until the first command ever
  arrives it never gives up (a slow-starting gait loses nothing: sim time stays at 0);
  afterwards, if no answer comes within `lockstep_timeout` (wall s) it logs, keeps the
  previous targets (the watchdog counts in sim time) and goes on — unless the gait's
  liveliness token still answers (the port's `gait_alive`): a gait that is alive is
  only slow (a long search in its tick, a loaded host) and is waited for, so that the run
  stays the same run; a gait that died is gone within milliseconds. With lockstep parties
  (services/sim/parties.py: the planner, vision) it then also waits for their
  acknowledgements before it steps.
Real time: the same publications every control period, paced to the wall clock
(× realtime_factor; 0: unpaced), clock with lockstep=false. After publishing tick k the
loop waits out the period, then applies every command received since in order (tick
ignored) and steps: a gait answering within the period acts on the very next step.

The loop runs in the physics process (services/sim/worker.py) or in the service's own
(`--no-physics-process`); the Port is what differs: a socket to the service, or the Node.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import replace
from typing import Protocol

import numpy as np
from ragno.services.sim.parties import Parties, party_names

from ragno.twin import state, substeps
from ragno.twin.engine import EPS

log = logging.getLogger("ragno.sim")
STALL_S = 0.25  # real time this far behind: re-anchor the pacing, no catch-up burst
RTF_WINDOW_S = 1.0  # the real-time factor is measured over this much wall time
REPORT_EVERY_S = 0.5  # figures to the service (its health message shows them)
REJECT_LOG_EVERY_S = 1.0  # a flood of bad commands logs once in this long
POLL_S = 0.1  # lockstep: the longest wait for a command before looking at the clock
SUBSTEPS_WAIT = 30.0  # s: the loop waits this long for the compiled substep loop to load


def load_substeps() -> threading.Thread:
    """The compiled substep loop (ragno/twin/substeps.py) loading on a thread while the
    model is built and settles; SimEngine steps with it once it is in (the same bits). The
    loop waits for it (`SimLoop.loading`) before its first tick in both time modes:
    compiling or loading holds the GIL for long stretches, which would stall the running
    physics, and in lockstep a wait after the first clock falls inside the run's measured
    time (a run's real-time factor counts from its first clock)."""

    def load() -> None:
        took = substeps.load()
        if took is None:
            log.info("physics: the substep loop runs in Python (numba off or missing)")
        elif took > 1.0:
            log.info("physics: the compiled substep loop took %.1f s to load", took)

    th = threading.Thread(target=load, daemon=True, name="substeps-load")
    th.start()
    return th


class Port(Protocol):
    """Where the loop's messages go and its commands come from."""

    stopping: bool  # set when the service stops (or the pipe to it is gone)
    gait_alive: bool  # lockstep: the gait's liveliness token answers (it may be busy)

    def publish(self, vec) -> None:
        """The tick as a state vector (ragno/twin/state.py; reused after the call)."""

    def commands(self) -> list:
        """Valid JointCommands received since the last call, in order (never blocks)."""

    def wait_command(self, timeout: float):
        """The next valid JointCommand, or None after `timeout` wall seconds."""

    def sleep(self, seconds: float) -> None:
        """Wait (real-time pacing), handling what arrives meanwhile."""

    def image(self, jpeg: bytes, sim_time: float) -> None:
        """A camera frame (from the camera's thread)."""

    def wait_acks(self, timeout: float) -> list:
        """Lockstep parties' acknowledgements (party, stamp, until, sent) received since the
        last call, after waiting up to `timeout` wall seconds for one."""

    def stats(self, figures: dict) -> None:
        """The loop's figures, about once a second and at the end."""


class SimLoop:
    """One engine, one port, the two time modes (module doc)."""

    def __init__(self, engine, cfg, port: Port):
        self.engine, self.cfg, self.port = engine, cfg, port
        self.stale = 0
        self.timeouts = 0
        self.resent = 0
        self.answered = False  # lockstep: a command for the current tick ever came
        self._vec = np.empty(state.SIZE)  # the tick, as the port takes it
        self._instabilities = 0
        self._last_reject_log = 0.0
        self.rtf = 0.0
        self.io_s = 0.0  # wall time in publish and command intake (real time)
        self._rtf_mark = (time.monotonic(), 0.0)
        self._next_report = 0.0
        self.camera = None
        self._next_frame = 0.0
        self.parties = Parties(party_names(cfg.lockstep_parties) if cfg.lockstep else ())
        self._frame: tuple[bytes, float] | None = None  # the last one, resent to parties
        self.loading: threading.Thread | None = None  # `load_substeps`, if it was started
        if cfg.camera:
            from ragno.twin.sensors import Camera

            self.camera = Camera(
                engine.m, cfg.camera_width, cfg.camera_height, cfg.jpeg_quality, self._image
            )

    # ------------------------------------------------------------------ figures
    def figures(self) -> dict:
        e = self.engine
        return {
            "rtf": self.rtf,
            "tick": e.tick,
            "sim_time": e.time,
            "commands_applied": e.commands_applied,
            "commands_rejected_engine": e.commands_rejected,
            "commands_stale": self.stale,
            "lockstep_timeouts": self.timeouts,
            "lockstep_resent": self.resent,
            "supply_current_a": e.supply_current(),
            "camera_frames": self.camera.frames if self.camera else 0,
            "io_us_per_tick": 1e6 * self.io_s / max(1, e.tick - 1),
            "instabilities": e.instabilities,
            "party_timeouts": self.parties.timeouts,
        }

    def set_params(self, cfg) -> None:
        """Live parameters (the service checked which may change)."""
        self.engine.p = replace(self.engine.p, watchdog_s=cfg.watchdog_ms / 1000.0)
        if self.camera:
            self.camera.quality = cfg.jpeg_quality
        self.cfg = cfg

    # ------------------------------------------------------------------ outputs
    def publish(self, lockstep: bool) -> None:
        e = self.engine
        inputs = self.cfg.lockstep_inputs + self.parties.sent() if lockstep else 0
        self.port.publish(state.fill(e, self._vec, lockstep, self.rtf, inputs))
        if self.camera and e.time >= self._next_frame - EPS:
            self._next_frame = e.time + 1.0 / self.cfg.camera_rate
            self.camera.offer(e.d.qpos, e.time, wait=self.cfg.lockstep)
            # The frame renders on the camera's thread; a frame party is waited for from
            # now, not from when the frame is out (by then the sim may have stepped on).
            self.parties.frame_time = e.time

    def _image(self, jpeg: bytes, sim_time: float) -> None:
        if self.parties:
            self._frame = (jpeg, sim_time)
        self.port.image(jpeg, sim_time)

    # ------------------------------------------------------------------- inputs
    def apply(self, cmd) -> None:
        why = self.engine.apply(cmd)
        if why is not None and time.monotonic() - self._last_reject_log > REJECT_LOG_EVERY_S:
            self._last_reject_log = time.monotonic()
            log.warning(
                "rejected a JointCommand: %s (%d rejected by the sim)",
                why,
                self.engine.commands_rejected,
            )

    # -------------------------------------------------------------------- loops
    def run(self) -> None:
        if self.loading is not None:
            self.loading.join(SUBSTEPS_WAIT)
            self.loading = None
        try:
            if self.cfg.lockstep:
                self.run_lockstep()
            else:
                self.run_realtime()
        finally:
            if self.camera:
                self.camera.close()
            self.port.stats(self.figures())

    def _done(self) -> bool:
        return self.port.stopping or (
            self.cfg.duration > 0 and self.engine.time >= self.cfg.duration - EPS
        )

    def _after_step(self) -> None:
        e = self.engine
        if e.instabilities != self._instabilities:
            self._instabilities = e.instabilities
            log.error(
                "physics diverged (%d times): MuJoCo reset the robot's state; the "
                "timestep or the scenario needs a look",
                e.instabilities,
            )
        now = time.monotonic()
        t0, s0 = self._rtf_mark
        if now - t0 >= RTF_WINDOW_S:
            self.rtf = (e.time - s0) / (now - t0)
            self._rtf_mark = (now, e.time)
        self._report(now)

    def _report(self, now: float) -> None:
        """The figures to the service, every REPORT_EVERY_S."""
        if now >= self._next_report:
            self._next_report = now + REPORT_EVERY_S
            self.port.stats(self.figures())

    def run_realtime(self) -> None:
        """Publish the tick, wait out the period taking what arrives, apply it, step: a
        command answering tick k's state acts in tick k's step (one period of latency,
        as in lockstep), not in the next one."""
        e, port = self.engine, self.port
        next_wall = time.monotonic()
        clock = time.perf_counter
        while not self._done():
            t0 = clock()
            self.publish(lockstep=False)
            self.io_s += clock() - t0
            next_wall = self._pace(next_wall)
            if port.stopping:
                return
            t0 = clock()
            cmds = port.commands()
            self.io_s += clock() - t0
            for cmd in cmds:
                self.apply(cmd)
            e.step()
            self._after_step()
        self.publish(lockstep=False)  # the final state, at the end time

    def _pace(self, next_wall: float) -> float:
        """Wait out the period (taking what arrives); the wall time the next one ends."""
        rate = self.cfg.realtime_factor
        if rate <= 0:  # unpaced
            return time.monotonic()
        next_wall += self.engine.period / rate
        delay = next_wall - time.monotonic()
        if delay < -STALL_S:
            return time.monotonic()
        if delay > 0:
            self.port.sleep(delay)
        return next_wall

    def _wait_for_tick(self, k: int):
        """The command answering tick k, or None after the timeout (module doc)."""
        started, waited = self.answered, 0.0
        deadline = time.monotonic() + self.cfg.lockstep_timeout
        resend = time.monotonic() + self.cfg.lockstep_resend
        while not self.port.stopping:
            now = time.monotonic()
            limit = min(deadline, resend) if started else resend
            cmd = self.port.wait_command(max(0.0, min(limit - now, POLL_S)))
            if cmd is None:
                now = time.monotonic()
                self._report(now)
                if started and now >= deadline and self.port.gait_alive:
                    # alive, only slow (a climb's search, a loaded host): a step on the old
                    # targets would make the run differ from the same run on a quiet host
                    waited += self.cfg.lockstep_timeout
                    log.info("lockstep: the gait is alive, %.0f s on tick %d: waiting", waited, k)
                    deadline = now + self.cfg.lockstep_timeout
                elif started and now >= deadline:
                    self.timeouts += 1
                    log.warning(
                        "lockstep: no command for tick %d within %.2f s; holding the "
                        "previous targets (%d timeouts)",
                        k,
                        self.cfg.lockstep_timeout,
                        self.timeouts,
                    )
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
            self._report(time.monotonic())
        return None

    def run_lockstep(self) -> None:
        e = self.engine
        clock = time.perf_counter
        while not self._done():
            t0 = clock()
            self.publish(lockstep=True)
            self.io_s += clock() - t0  # the wait for the answer is the round trip
            cmd = self._wait_for_tick(e.tick)
            if self.port.stopping:
                break
            if self.parties:
                self._wait_for_parties(e.time)
            if cmd is not None:
                self.apply(cmd)
            e.step()
            self._after_step()
        if not self.port.stopping:
            self.publish(lockstep=True)

    def _wait_for_parties(self, t: float) -> None:
        """Until every lockstep party has acknowledged what it needs of tick time t
        (services/sim/parties.py); a frame party is sent the awaited frame again every
        `lockstep_resend` s (camera frames may be dropped on the way)."""
        parties, port = self.parties, self.port
        deadline = time.monotonic() + self.cfg.lockstep_party_timeout
        resend = time.monotonic() + self.cfg.lockstep_resend
        while not port.stopping:
            for ack in port.wait_acks(0.0):
                parties.take(*ack)
            waiting = parties.waiting(t)
            if not waiting:
                return
            now = time.monotonic()
            if parties.started() and now >= deadline:
                parties.timeouts += 1
                log.warning(
                    "lockstep: no acknowledgement from %s for t=%.3f s within %.2f s; going "
                    "on (%d party timeouts)",
                    ", ".join(waiting),
                    t,
                    self.cfg.lockstep_party_timeout,
                    parties.timeouts,
                )
                return
            if now >= resend:
                resend = now + self.cfg.lockstep_resend
                if self._frame is not None:
                    port.image(*self._frame)
            self._report(now)
            for ack in port.wait_acks(POLL_S):
                parties.take(*ack)
