"""The predictive display's model: a short step run ahead on the gait engine and the MuJoCo robot.

The same gait engine the gait service runs (`ragno.gait.GaitEngine`, with the gait
service's parameters) drives the same MuJoCo robot the sim runs (`ragno.twin.SimEngine`,
with the sim's physics parameters and terrain), in lockstep and as fast as the machine
goes, from the robot's present pose. The robot stands at the start (the short-step mode
is used from a stand: every short step ends with one); what comes out is the trail, the
end pose, the feet at the end, the stability margin along the way and any mutual leg
collision (ragno.robot.stability.adjacent_leg_clearance on the simulated joints).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
from ragno.services.console.steps import SETTLE_S, STILL_S, ShortStep

from ragno.gait import GaitEngine, GaitSettings, Sensors
from ragno.msgs import LegMode
from ragno.robot import stability
from ragno.robot.geometry import ADJACENT_LEGS, LEG_NAMES
from ragno.scenario import Scenario, Start
from ragno.twin.settings import PhysicsSettings, engine_params

TRAIL_EVERY = 5  # ticks between trail samples (10 Hz at 50 Hz control)
LEAD_S = 0.1  # s the robot stands in the prediction before the velocity starts
MARGIN_FLOOR = -0.05  # m shown for "fewer than three feet down" (-inf)


@dataclass
class Prediction:
    """What a short step is predicted to do (world frame, m and rad)."""

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    trail: list[tuple[float, float, float]]  # (x, y, yaw) every TRAIL_EVERY ticks
    margins: list[float]  # m, the gait's support margin at the trail samples
    min_margin: float
    feet: list[tuple[float, float]]  # the feet at the end, world (x, y)
    collisions: list[str] = field(default_factory=list)  # "t=1.20 s lf-lm 3 mm"
    min_clearance: float = math.inf  # m between neighbouring legs' links
    sim_s: float = 0.0  # s simulated
    wall_s: float = 0.0  # s it took
    fell: bool = False

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["min_clearance"] = None if math.isinf(self.min_clearance) else self.min_clearance
        return d


def physics_from_params(params: dict) -> PhysicsSettings:
    """The sim's physics settings out of its parameter reply (other keys ignored)."""
    names = {f.name for f in dataclasses.fields(PhysicsSettings)}
    return PhysicsSettings().updated(
        {k: v for k, v in params.items() if k in names}, source="sim params"
    )


def gait_from_params(params: dict) -> GaitSettings:
    """The gait service's settings out of its parameter reply; real-time mode."""
    names = {f.name for f in dataclasses.fields(GaitSettings)}
    changes = {k: v for k, v in params.items() if k in names}
    changes["lockstep"] = False
    return GaitSettings().updated(changes, source="gait params")


class Predictor:
    """Runs short steps ahead. Build once per terrain (the MuJoCo model is compiled then)."""

    def __init__(self, scenario: Scenario, physics: PhysicsSettings | None = None):
        self.scenario = scenario
        self.physics = physics or PhysicsSettings()
        self._sim = None  # the SimEngine, built at the first run

    def run(
        self,
        step: ShortStep,
        pose: tuple[float, float, float],
        gait: GaitSettings | None = None,
    ) -> Prediction:
        """The short step `step` from the pose (x, y, yaw), walked by `gait` settings."""
        from ragno.twin.engine import SimEngine  # mujoco loads here, not at import

        t_wall = time.perf_counter()
        gs = (gait or GaitSettings()).updated({"gait": step.gait}, source="short step")
        sc = dataclasses.replace(
            self.scenario, start=Start(x=pose[0], y=pose[1], yaw_deg=math.degrees(pose[2]))
        )
        sim = self._sim
        if sim is None or sim.period != 1.0 / gs.rate_hz:
            sim = self._sim = SimEngine(sc, engine_params(self.physics, gs.rate_hz))
        else:  # the compiled model again, the robot put down standing at the new start
            sim.scenario = sc
            sim.reset()
        eng = GaitEngine(gs)
        hold_until = LEAD_S + step.duration(gs)
        start = _pose(sim)
        trail, margins, collisions = [start], [], []
        min_margin, min_clear, still_since = math.inf, math.inf, None
        k, dt = 0, 1.0 / gs.rate_hz
        while True:
            t = k * dt
            moving = LEAD_S <= t < hold_until
            eng.set_velocity(*(step.velocity() if moving else (0.0, 0.0, 0.0)))
            tick = eng.step(t, _sensors(sim))
            if tick.q is not None:
                sim.apply(_command(tick, k + 1))
            sim.step()
            k += 1
            margin = max(MARGIN_FLOOR, tick.margin)
            min_margin = min(min_margin, margin)
            clear = stability.adjacent_leg_clearance(sim.joint_angles())
            min_clear = min(min_clear, float(clear.min()))
            for pair in np.flatnonzero(clear < 0.0):
                if len(collisions) < 20:
                    a, b = ADJACENT_LEGS[pair]
                    collisions.append(
                        f"t={t:.2f} s {LEG_NAMES[a]}-{LEG_NAMES[b]} {-1000 * clear[pair]:.0f} mm"
                    )
            if k % TRAIL_EVERY == 0:
                trail.append(_pose(sim))
                margins.append(margin)
            if t >= hold_until:
                # stood: no leg has swung for STILL_S (the criterion the execution uses)
                still_since = (still_since or t) if not tick.swing.any() else None
                if (still_since is not None and t - still_since >= STILL_S) or (
                    t - hold_until >= SETTLE_S
                ):
                    break
        end = _pose(sim)
        body = sim.body_pose()
        return Prediction(
            start=start,
            end=end,
            trail=trail + [end],
            margins=margins,
            min_margin=min_margin,
            feet=[(float(f[0]), float(f[1])) for f in sim.feet_world()],
            collisions=collisions,
            min_clearance=min_clear,
            sim_s=k * dt,
            wall_s=time.perf_counter() - t_wall,
            fell=bool(abs(body[3]) > 0.8 or abs(body[4]) > 0.8),
        )


# The prediction's own process (ShortSteps runs it there, so that it has a core of its own
# and the console's event loop and Zenoh callbacks never wait for its GIL).
_WORKER: Predictor | None = None


def init_worker(scenario: Scenario, physics: PhysicsSettings | None) -> None:
    """The worker process's initializer: its Predictor on the sim's terrain."""
    global _WORKER
    _WORKER = Predictor(scenario, physics)


def worker_ready() -> bool:
    """A no-op the console submits at start, so the worker is up before the first preview."""
    return _WORKER is not None


def run_in_worker(step: ShortStep, pose: tuple[float, float, float], gait: GaitSettings):
    """Predictor.run in the worker process (init_worker first)."""
    if _WORKER is None:
        raise RuntimeError("the prediction worker was not initialised")
    return _WORKER.run(step, pose, gait)


def _pose(sim) -> tuple[float, float, float]:
    p = sim.body_pose()
    return (float(p[0]), float(p[1]), float(p[5]))


def _sensors(sim) -> Sensors:
    js, ct, imu = sim.joint_state_msg(), sim.contacts_msg(), sim.imu_msg()
    return Sensors(
        joints=np.asarray(js.position, dtype=float),
        contacts=np.asarray(ct.contact, dtype=bool),
        blocked=np.asarray(js.blocked, dtype=bool),
        tilt=(imu.roll, imu.pitch),
        gyro_z=imu.gyro_z,
    )


def _command(tick, n: int):
    from ragno.msgs import JointCommand

    modes = tick.modes or [LegMode.LEG_MODE_STANCE] * 6
    return JointCommand(position=tick.q.tolist(), mode=modes, tick=n)
