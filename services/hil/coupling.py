"""The MuJoCo physics and the firmware harness, stepped side by side one sync period at a time."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np
from ragno.services.hil import harness as hh
from ragno.services.hil import signals
from ragno.services.hil.faults import Faults
from ragno.services.hil.settings import HilSettings

from ragno.msgs import keys
from ragno.scenario import Scenario
from ragno.twin.settings import engine_params

# Both count the same sync periods, so any gap between harness and physics time is a bug
# (beyond the microsecond rounding of the harness's clock).
MAX_DRIFT_S = 1e-6


class Coupling:
    """Every sync period the harness gets the sensor voltages of the physics state at the
    period's start, the physics steps through the period with the servo targets measured
    on the leg pins at its start (both at once, on two cores), then the harness reports
    the pulses at the period's end.

    Usable without a network (tests, benchmarks): `start()`, then `step()` per period.
    """

    def __init__(self, cfg: HilSettings, scenario: Scenario, robot: str = keys.ROBOT_DEFAULT):
        from ragno.twin.engine import SimEngine

        self.cfg = cfg
        self.sync_s = cfg.sync_ms / 1000.0
        self.engine = SimEngine(scenario, engine_params(cfg, 1.0 / self.sync_s))
        given = cfg.run_dir or os.environ.get("RAGNO_HIL_DIR", "")
        run_dir = Path(given or f"/tmp/ragno-hil-{robot}")
        self._auto_dir = run_dir if not given else None
        self.faults = Faults.from_settings(
            cfg.horn_offsets_us, cfg.reversed_servos, cfg.swap_cs, cfg.dead_legs
        )
        self.harness = hh.Harness(
            master_elf=cfg.master_elf or hh.MASTER_ELF,
            leg_elf=cfg.leg_elf or hh.LEG_ELF,
            board=cfg.board or hh.BOARD,
            run_dir=run_dir,
            quantum_us=cfg.quantum_us,
            sync_us=int(round(cfg.sync_ms * 1000)),
            max_speed=0.0 if cfg.lockstep else cfg.realtime_factor,
            swap_cs=self.faults.swap_cs,
            dead_legs=self.faults.dead_legs,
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
        q, on = signals.pulses_to_angles(self.faults.joint_pulses(widths_us))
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
        if drift > MAX_DRIFT_S:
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
