"""What `ragno sim` and `ragno hil` share: scenario, time, physics, sensors; the engine's params."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from ragno.config import Settings, param
from ragno.scenario import Scenario, load_scenario, parse_scenario

if TYPE_CHECKING:
    from ragno.twin.engine import EngineParams

# A run without --scenario: flat ground, no timeline, for longer than anyone waits.
DEFAULT_SCENARIO = "name: flat\ndescription: flat ground, no timeline\nduration: 3600\n"


@dataclass
class PhysicsSettings(Settings):
    """The simulated robot's run. SimSettings and HilSettings extend it with their own."""

    scenario: str = param("", help="scenario file (docs/scenarios.md); empty: flat ground")
    lockstep: bool = param(False, help="advance a tick only when the gait answered it")
    duration: float = param(
        0.0, min=0.0, max=1e7, help="stop after this much simulated time, s (0: until stopped)"
    )
    control_rate: float = param(
        50.0, min=5.0, max=500.0, help="control tick rate (sim/clock, the lockstep tick), Hz"
    )
    timestep: float = param(0.002, min=0.0002, max=0.01, help="physics step, s")
    solver_iterations: int = param(50, min=1, max=500, help="MuJoCo Newton iterations")
    # 0 is the unpaced run (benchmarks, a fast batch); below it a rate has no meaning.
    realtime_factor: float = param(
        1.0,
        min=0.0,
        max=1000.0,
        help="real-time mode: at most this many simulated s per wall s (0: as fast as it goes)",
    )
    lockstep_timeout: float = param(
        2.0,
        min=0.01,
        max=3600.0,
        help="lockstep: wall s to wait for a tick's command (the sim: once the gait is gone)",
    )
    lockstep_resend: float = param(
        0.5, min=0.01, max=60.0, help="lockstep: republish the awaited tick this often (wall s)"
    )
    noise: bool = param(
        True, help="sensor noise (hil: accelerometer and gyro only; quantisation is always on)"
    )
    seed: int = param(0, min=0, help="noise seed (0: the scenario's seed)")
    gyro_bias: float = param(0.005, min=-1.0, max=1.0, help="yaw-rate gyro bias, rad/s")
    switch_force: float = param(1.0, min=0.01, max=100.0, help="foot switch closes above, N")
    switch_hysteresis: float = param(
        0.4, min=0.0, max=50.0, help="foot switch opens below switch_force minus this, N"
    )

    def time_mode(self) -> str:
        """How simulated time runs, for the start-up log."""
        if self.lockstep:
            return "lockstep"
        if self.realtime_factor > 0:
            return f"real time x{self.realtime_factor:g}"
        return "real time, unpaced"


def scenario_of(cfg: PhysicsSettings) -> Scenario:
    """The scenario the settings name (ScenarioError if it is bad), or flat ground."""
    if not cfg.scenario:
        return parse_scenario(DEFAULT_SCENARIO, "<built-in flat>")
    return load_scenario(cfg.scenario)


def engine_params(cfg: PhysicsSettings, control_rate: float, **service) -> EngineParams:
    """The engine's parameters: the shared settings, the engine's tick (`control_rate`: the
    sim's control rate, hil's sync rate) and the service's own EngineParams fields."""
    # Imported here: mujoco loads only once a robot is built, so `ragno sim --help` is quick.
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
        control_rate=control_rate,
        seed=cfg.seed,
        solver_iterations=cfg.solver_iterations,
        sensors=sensors,
        **service,
    )
