"""A kinematic walk: the engine on a perfect robot (exact servos, no foot slip), recorded per tick.

For tests and figures that are about the gait itself, without physics: the body moves
exactly by the executed twist, so stance feet must stay put in the world, and the
support margin is measured independently with `ragno.robot.stability.stability_margin` on
the commanded joints (level body, flat ground).

    rec = walk(GaitSettings(gait="tripod"), [(0.0, {"velocity": (0.1, 0, 0)}),
                                              (3.0, {"gait": "wave"})], duration=8.0)
    rec.margin.min(), rec.feet_world, rec.stance ...
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from ragno.gait.engine import GaitEngine, Tick
from ragno.gait.settings import GaitSettings
from ragno.gait.tick import Sensors
from ragno.gait.trajectory import body_motion
from ragno.robot import kinematics, stability

SWITCH_TOL = 0.001  # m: a foot this close above the ground closes its switch


@dataclass
class Record:
    """Arrays over the ticks of a walk (k ticks)."""

    t: np.ndarray  # (k,)
    q: np.ndarray  # (k, 18)
    feet: np.ndarray  # (k, 6, 3) commanded, body frame
    feet_world: np.ndarray  # (k, 6, 3)
    stance: np.ndarray  # (k, 6) bool
    margin: np.ndarray  # (k,) ragno.robot.stability margin of the commanded pose
    pose: np.ndarray  # (k, 3) body x, y, yaw
    twist: np.ndarray  # (k, 3) executed
    gait: list[str]
    transitioning: np.ndarray
    reasons: list[str]
    ticks: list[Tick]


def _apply(eng: GaitEngine, cmd: dict) -> None:
    if "velocity" in cmd:
        eng.set_velocity(*cmd["velocity"])
    if any(k in cmd for k in ("gait", "action", "changes")):
        eng.command(cmd.get("action"), cmd.get("gait"), cmd.get("changes"))


class KinematicWalk:
    """Step an engine on the perfect robot; `copy()` forks a walk (e.g. at a switch).

    `ground(x, y)`: the ground's height (m, world) under a point; given, the robot has foot
    switches, closed when a foot is on or below it (the body still moves exactly).
    """

    def __init__(self, settings: GaitSettings | None = None, dt: float = 0.02, ground=None):
        self.eng = GaitEngine(settings or GaitSettings())
        self.ground = ground
        self.eng.reset()
        self.dt = dt
        self.k = 0
        self.pose = np.zeros(3)
        self.rows: list = []

    def copy(self) -> KinematicWalk:
        other = copy.copy(self)
        other.eng = copy.deepcopy(self.eng)
        other.pose = self.pose.copy()
        other.rows = []
        return other

    def step(self, cmd: dict | None = None) -> Tick:
        if cmd:
            _apply(self.eng, cmd)
        t = self.k * self.dt
        tick = self.eng.step(t, self._sensors())
        # the body moved by the twist the engine carried the stance feet with this tick
        x, y, yaw = self.pose
        c, s = math.cos(yaw), math.sin(yaw)
        if self.k > 0:
            dx, dy, dth = (float(v) for v in body_motion(tick.twist, self.dt))
            x, y, yaw = x + c * dx - s * dy, y + s * dx + c * dy, yaw + dth
            c, s = math.cos(yaw), math.sin(yaw)
        self.pose = np.array([x, y, yaw])
        world = np.empty((6, 3))
        world[:, 0] = x + c * tick.feet[:, 0] - s * tick.feet[:, 1]
        world[:, 1] = y + s * tick.feet[:, 0] + c * tick.feet[:, 1]
        world[:, 2] = tick.feet[:, 2] - self.eng.ground_z()  # above the flat ground
        self.rows.append((t, tick, world, self.pose.copy()))
        self.k += 1
        return tick

    def _sensors(self) -> Sensors | None:
        if self.ground is None or not self.rows:
            return None
        world = self.rows[-1][2]
        below = [world[i, 2] - self.ground(world[i, 0], world[i, 1]) for i in range(6)]
        return Sensors(contacts=np.array(below) <= SWITCH_TOL)

    def run(self, until: float, timeline=()) -> KinematicWalk:
        events = sorted(timeline, key=lambda e: e[0])
        while self.k * self.dt < until - 1e-9:
            t = self.k * self.dt
            cmd: dict = {}
            while events and events[0][0] <= t + 1e-9:
                cmd.update(events.pop(0)[1])
            self.step(cmd)
        return self

    def record(self) -> Record:
        ticks = [r[1] for r in self.rows]
        q = np.array([tk.q for tk in ticks])
        stance = np.array([tk.stance for tk in ticks])
        pose0 = kinematics.standing_body_pose()
        margin = stability.stability_margin(np.broadcast_to(pose0, (len(q), 6)), q, stance)
        return Record(
            np.array([r[0] for r in self.rows]),
            q,
            np.array([tk.feet for tk in ticks]),
            np.array([r[2] for r in self.rows]),
            stance,
            np.asarray(margin),
            np.array([r[3] for r in self.rows]),
            np.array([tk.twist for tk in ticks]),
            [tk.gait.name for tk in ticks],
            np.array([tk.transitioning for tk in ticks]),
            [tk.clamp_reason for tk in ticks],
            ticks,
        )


def walk(
    settings: GaitSettings | None = None, timeline=(), duration: float = 5.0, dt: float = 0.02
) -> Record:
    """Run a timeline [(t, {"velocity": (vx, vy, wz), "gait": ..., "action": ...,
    "changes": {...}})] on the perfect robot and return the record."""
    return KinematicWalk(settings, dt).run(duration, timeline).record()
