"""The gait service's parameters: one typed, range-checked Settings (file, env, flags, queryable).

`GaitParams` fields of a gait command map onto these: cycle_period and duty_factor set
the `<gait>_period` / `<gait>_duty` of the gait they name (or the present one).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ragno.config import ConfigError, Settings, param
from ragno.gait.strategy import AUTO, SOURCES
from ragno.robot.geometry import ROBOT

GAITS = ("tripod", "ripple", "wave")
GAIT_CHOICES = GAITS + (AUTO,)  # auto: tripod, or a more stable one on irregular ground


@dataclass
class GaitSettings(Settings):
    rate_hz: float = param(
        50.0, min=10.0, max=500.0, help="control rate in real-time mode, Hz (servos refresh at 50)"
    )
    lockstep: bool = param(
        False,
        help="answer the sim's lockstep clock only (also switched on by the first lockstep Clock)",
    )
    gait: str = param(
        "tripod",
        choices=GAIT_CHOICES,
        help="gait at start; auto: tripod on smooth ground, ripple or wave on irregular ground",
    )
    step_height: float = param(0.015, min=0.005, max=0.05, help="foot lift, m")
    stride: float = param(
        0.09, min=0.0, max=0.14, help="maximum stride length (stance travel of a foot), m"
    )
    tripod_period: float = param(0.7, min=0.3, max=10.0, help="tripod cycle period, s")
    ripple_period: float = param(1.05, min=0.45, max=15.0, help="ripple cycle period, s")
    wave_period: float = param(2.1, min=0.9, max=30.0, help="wave cycle period, s")
    tripod_duty: float = param(0.5, min=0.5, max=0.75, help="tripod duty factor")
    ripple_duty: float = param(2 / 3, min=0.6666, max=0.85, help="ripple duty factor")
    wave_duty: float = param(5 / 6, min=0.8333, max=0.95, help="wave duty factor")
    body_height: float = param(
        round(ROBOT.body_height, 4),
        min=0.04,
        max=0.10,
        help="body origin above the ground while standing, m",
    )
    sit_height: float = param(
        0.035, min=0.03, max=0.06, help="body height when sat (a crouch: the legs are short), m"
    )
    leveling: bool = param(True, help="level roll and pitch on the inclinometer")
    level_gain: float = param(2.0, min=0.0, max=20.0, help="leveling integral gain, 1/s")
    level_max_deg: float = param(12.0, min=0.0, max=20.0, help="largest leveling angle, deg")
    heading_hold: bool = param(True, help="hold the heading on the integrated gyro")
    heading_gain: float = param(1.5, min=0.0, max=10.0, help="heading gain, 1/s")
    max_accel: float = param(0.4, min=0.01, max=5.0, help="body acceleration limit, m/s^2")
    max_yaw_accel: float = param(2.0, min=0.05, max=20.0, help="yaw acceleration, rad/s^2")
    min_margin: float = param(
        0.012, min=0.0, max=0.06, help="stability margin a commanded stride keeps, m"
    )
    lift_margin: float = param(
        0.006, min=0.0, max=0.06, help="margin the other feet must keep for a leg to lift, m"
    )
    joint_speed_max: float = param(
        5.0, min=0.5, max=10.0, help="fastest joint motion a stride may ask, rad/s"
    )
    state_timeout: float = param(
        0.5, min=0.05, max=10.0, help="no joint state for this long: hold a stable stance, s"
    )
    contact_touchdown: bool = param(True, help="a swing foot lands early on its foot switch")
    climb: bool = param(
        False,
        help="climbing (ragno.gait.climbing): a leg stopped by an edge steps over it, a foot "
        "finding no ground feels down in the air, the body is raised and pitched for it",
    )
    strategy: bool = param(
        True,
        help="change the gait strategy on repeated early/missed contacts (ragno.gait.strategy)",
    )
    strategy_source: str = param(
        "both",
        choices=SOURCES,
        help="events counted: reflex/events, the gait's own foot "
        "switches, or both (one contact counts once)",
    )
    strategy_events: int = param(
        3,
        min=1,
        max=50,
        help="early/missed contacts within the window that raise the caution level",
    )
    strategy_window: float = param(4.0, min=0.2, max=120.0, help="event window, s")
    strategy_clean_cycles: float = param(
        3.0,
        min=0.5,
        max=100.0,
        help="gait cycles without an event that lower the caution level by one",
    )
    strategy_max_level: int = param(1, min=1, max=4, help="highest caution level")
    strategy_step_gain: float = param(
        0.008, min=0.0, max=0.03, help="step height added per caution level, m"
    )
    strategy_speed_scale: float = param(
        1.0, min=0.1, max=1.0, help="commanded speed factor per caution level"
    )

    def period(self, gait: str) -> float:
        return float(getattr(self, f"{gait}_period"))

    def duty(self, gait: str) -> float:
        return float(getattr(self, f"{gait}_duty"))


def _one_gait(key: str, gait: str) -> None:
    if gait == AUTO:
        raise ConfigError(
            f"{key} with gait auto: a cycle period or duty factor is one gait's; "
            "set tripod_period, ripple_duty, ... instead"
        )


def changes_from_gait_params(params: Any, gait: str) -> dict[str, Any]:
    """Settings changes from a ragno.msgs.GaitParams (set fields only) for `gait`."""
    out: dict[str, Any] = {}
    for name in ("step_height", "stride", "body_height", "leveling"):
        if params.HasField(name):
            out[name] = getattr(params, name)
    if params.HasField("cycle_period"):
        _one_gait("cycle_period", gait)
        out[f"{gait}_period"] = params.cycle_period
    if params.HasField("duty_factor"):
        _one_gait("duty_factor", gait)
        out[f"{gait}_duty"] = params.duty_factor
    return out


def changes_from_scenario(params: dict[str, Any], gait: str) -> dict[str, Any]:
    """The same mapping for a scenario's gait section (plain dict)."""
    out: dict[str, Any] = {}
    for k, v in params.items():
        if k == "cycle_period":
            _one_gait(k, gait)
            out[f"{gait}_period"] = v
        elif k == "duty_factor":
            _one_gait(k, gait)
            out[f"{gait}_duty"] = v
        else:
            out[k] = v
    return out


__all__ = [
    "GAITS",
    "GAIT_CHOICES",
    "ConfigError",
    "GaitSettings",
    "changes_from_gait_params",
    "changes_from_scenario",
]
