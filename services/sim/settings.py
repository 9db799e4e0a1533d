"""The sim's settings: the shared physics plus watchdog, camera, process layout; engine params."""

from __future__ import annotations

from dataclasses import dataclass

from ragno.config import param
from ragno.twin import settings as twin
from ragno.twin.settings import PhysicsSettings


@dataclass
class SimSettings(PhysicsSettings):
    """`ragno sim`: the shared physics settings, the command watchdog, camera, processes."""

    watchdog_ms: float = param(
        250.0, min=10.0, max=60000.0, help="hold the pose after this long without commands (sim ms)"
    )
    camera: bool = param(False, help="render the front camera (MUJOCO_GL=egl)")
    camera_width: int = param(320, min=16, max=1920)
    camera_height: int = param(240, min=16, max=1080)
    camera_rate: float = param(10.0, min=0.1, max=60.0, help="frames per sim second")
    jpeg_quality: int = param(80, min=10, max=100)
    lockstep_parties: str = param(
        "",
        help="lockstep: services (comma-separated) whose sim/ack the sim also waits for, "
        "e.g. planner,vision",
    )
    lockstep_party_timeout: float = param(
        30.0,
        min=0.1,
        max=3600.0,
        help="lockstep: wall s to wait for a party's acknowledgement before going on (a "
        "frame's analysis takes seconds on a loaded host; going on loses the repeatability)",
    )
    lockstep_inputs: int = param(
        0,
        min=0,
        help="lockstep: commands for the gait put before the sim started (`ragno run` "
        "sends its timeline so): each tick's clock counts them, and the gait steps no tick "
        "before it has them",
    )
    physics_process: bool | None = param(
        None,
        help="run the physics in its own process (off: in this one, sharing its GIL with the "
        "I/O); unset: its own in real time, this one in lockstep",
    )


# Parameters that may change while running (the rest shape the model: restart).
LIVE = frozenset(
    {
        "realtime_factor",
        "lockstep_timeout",
        "lockstep_resend",
        "lockstep_party_timeout",
        "watchdog_ms",
        "camera_rate",
        "jpeg_quality",
        "duration",
    }
)


def engine_params(cfg: SimSettings):
    """The engine's parameters: a tick per control period, the sim's watchdog and camera."""
    return twin.engine_params(
        cfg,
        cfg.control_rate,
        watchdog_s=cfg.watchdog_ms / 1000.0,
        offscreen=(cfg.camera_width, cfg.camera_height),
    )
