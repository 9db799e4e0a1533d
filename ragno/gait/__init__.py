"""The pure gait library: patterns, scheduling, foot paths, stride clamping, posture, odometry.

    from ragno.gait import GaitEngine, GaitSettings, Sensors
    eng = GaitEngine(GaitSettings(gait="tripod"))
    eng.reset()                       # or the first measured joint vector
    eng.set_velocity(0.12, 0.0, 0.0)
    tick = eng.step(t, Sensors(...))  # tick.q: 18 joint references, tick.swing, ...
    eng.command(gait="wave")          # switch while walking

See docs/gait.md.
"""

from ragno.gait.engine import ACTIONS, GaitEngine
from ragno.gait.odometry import Odometry
from ragno.gait.patterns import PATTERNS, RIPPLE, TRIPOD, WAVE, GaitPattern, min_feet_down, pattern
from ragno.gait.scheduler import LegScheduler
from ragno.gait.settings import GAITS, GaitSettings
from ragno.gait.stride import CycleSpec, StrideLimit, StrideLimiter, cycle_feet
from ragno.gait.tick import Sensors, Tick

__all__ = [
    "ACTIONS",
    "GAITS",
    "PATTERNS",
    "RIPPLE",
    "TRIPOD",
    "WAVE",
    "CycleSpec",
    "GaitEngine",
    "GaitPattern",
    "GaitSettings",
    "LegScheduler",
    "Odometry",
    "Sensors",
    "StrideLimit",
    "StrideLimiter",
    "Tick",
    "cycle_feet",
    "min_feet_down",
    "pattern",
]
