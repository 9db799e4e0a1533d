"""What a scenario run produced (the Recorder) and the figures `ragno run` reports from it."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ragno.msgs.stamps import stamp_s
from ragno.robot.geometry import ROBOT
from ragno.robot.kinematics import rpy_matrix
from ragno.robot.plane import polygon_distance, robot_footprint, transform
from ragno.scenario import Scenario, ground_level

FALL_TILT_DEG = 45.0
FALL_CLEARANCE = 0.03  # m: body origin this close to the ground is a body on the ground
GOAL_TOLERANCE = 0.10  # m: truth this close to the goal has reached it
DISTANCE_SAMPLE_S = 0.1  # s between the poses the distance walked is summed over (no jitter)
NO_MARGIN = -1.0  # the margin gait/phase carries before the gait is initialised
MAX_CLAMP_REASONS = 6  # distinct clamp reasons reported
DEVIATION_SAMPLES = 500  # about this many poses checked against the straight path
CLEARANCE_SAMPLES = 1000  # about this many poses checked against each obstacle
GAIT_NAMES = {1: "tripod", 2: "wave", 3: "ripple"}  # GaitType values


@dataclass
class Recorder:
    """What the run produced, collected from the Zenoh callbacks."""

    poses: list = field(default_factory=list)  # (t, x, y, z, roll, pitch, yaw)
    margins: list = field(default_factory=list)  # (t, margin, gait, clamp reason)
    currents: list = field(default_factory=list)
    clocks: list = field(default_factory=list)  # (sim_time, wall)
    reached: float | None = None  # sim time the goal was reached
    odometry: tuple | None = None  # the latest state/odometry: (t, x, y, yaw)
    odometry_track: list = field(default_factory=list)  # every state/odometry, as above
    fused_track: list = field(default_factory=list)  # every state/pose (vision's), as above
    _joints_stamp: float | None = None
    _goal_looked: int = 0  # truth poses goal_reached_at has looked at
    lock: threading.Lock = field(default_factory=threading.Lock)
    new_clock: threading.Event = field(default_factory=threading.Event)

    def on_pose(self, m) -> None:
        t = stamp_s(m)
        with self.lock:
            # A lockstep sim republishes the tick its gait is slow to answer, unchanged:
            # counted once, or the figures would depend on how loaded the machine was.
            if not self.poses or t != self.poses[-1][0]:
                self.poses.append((t, m.x, m.y, m.z, m.roll, m.pitch, m.yaw))

    def on_phase(self, m) -> None:
        with self.lock:
            self.margins.append((stamp_s(m), m.stability_margin, m.gait, m.clamp_reason))

    def on_joints(self, m) -> None:
        t = stamp_s(m)
        with self.lock:
            if t != self._joints_stamp:  # a republished tick once, as for the poses
                self._joints_stamp = t
                self.currents.append(m.supply_current_a)

    def on_odometry(self, m) -> None:
        with self.lock:
            self.odometry = (stamp_s(m), m.x, m.y, m.yaw)
            self.odometry_track.append(self.odometry)

    def on_fused(self, m) -> None:
        with self.lock:
            self.fused_track.append((stamp_s(m), m.x, m.y, m.yaw))

    def on_clock(self, m) -> None:
        with self.lock:
            # A lockstep sim republishes a tick its gait is slow to answer: one tick.
            if not self.clocks or m.sim_time != self.clocks[-1][0]:
                self.clocks.append((m.sim_time, time.monotonic()))
        self.new_clock.set()

    def first_reached(self, goal) -> float | None:
        """Sim time of the first truth pose within GOAL_TOLERANCE of `goal`, over every pose
        received in time order (what the run's figures are cut to; `goal_reached_at`, which
        ends the run, takes them in their order of arrival as the run goes)."""
        with self.lock:
            for t, x, y, *_ in sorted(self.poses):
                if math.hypot(x - goal.x, y - goal.y) < GOAL_TOLERANCE:
                    return t
        return None

    def cut(self, end: float) -> None:
        """Forget the truth poses and odometry after sim time `end`."""
        with self.lock:
            self.poses = [p for p in self.poses if p[0] <= end]
            kept = [o for o in self.odometry_track if o[0] <= end]
            self.odometry_track = kept
            self.odometry = max(kept) if kept else None
            self.fused_track = [o for o in self.fused_track if o[0] <= end]

    def has_tick(self, t: float) -> bool:
        """The tick of sim time t is in: its truth pose and joint state, and the gait's
        phase and odometry answering it (the truth pose has a lower priority than the
        clock, the gait answers after it: both can come after the clock of the tick)."""
        with self.lock:
            stamps = (
                max((p[0] for p in self.poses), default=-math.inf),
                self._joints_stamp if self._joints_stamp is not None else -math.inf,
                max((m[0] for m in self.margins), default=-math.inf),
                self.odometry[0] if self.odometry is not None else -math.inf,
            )
        return all(s >= t - 1e-6 for s in stamps)

    def goal_reached_at(self, goal) -> float | None:
        """Sim time of the first truth pose within GOAL_TOLERANCE of `goal` among those
        received (None: not yet): every pose since the last call is looked at, however
        seldom it is called."""
        if goal is None:
            return None
        with self.lock:
            while self.reached is None and self._goal_looked < len(self.poses):
                t, x, y = self.poses[self._goal_looked][:3]
                self._goal_looked += 1
                if math.hypot(x - goal.x, y - goal.y) < GOAL_TOLERANCE:
                    self.reached = t
            return self.reached

    @property
    def sim_time(self) -> float:
        with self.lock:
            return self.clocks[-1][0] if self.clocks else -math.inf


def metrics(rec: Recorder, sc: Scenario) -> dict:
    """The run's figures (README of `ragno run`: docs/gait.md)."""
    with rec.lock:
        p = np.array(sorted(rec.poses)) if rec.poses else np.zeros((0, 7))
        ph = list(rec.margins)
        clocks = list(rec.clocks)
        cur = list(rec.currents)
        odom = rec.odometry
        fused = max(rec.fused_track) if rec.fused_track else None
    if len(p) < 2:
        raise RuntimeError("no ground-truth poses were received (did the sim run?)")
    tilt = _tilt_deg(p)
    t = p[:, 0]
    second_half = t >= t[0] + float(t[-1] - t[0]) / 2
    gaits = [m[2] for m in ph]
    return {
        "scenario": sc.name,
        **_motion(p),
        "max_tilt_deg": round(float(tilt.max()), 2),
        "min_body_clearance_m": round(body_clearance(p, sc), 4),
        "steady_tilt_deg": round(float(tilt[second_half].max()), 2),
        "min_stability_margin_m": _min_margin(ph),
        "fell": _fell(p, sc, tilt),
        "gait_switches": sum(1 for a, b in zip(gaits, gaits[1:], strict=False) if a != b),
        "final_gait": GAIT_NAMES.get(gaits[-1], "?") if gaits else None,
        "rtf": round(_real_time_factor(clocks), 3),
        "supply_current_a": round(float(np.mean(cur)), 3) if cur else None,
        "clamp_reasons": sorted({m[3] for m in ph if m[3]})[:MAX_CLAMP_REASONS],
        "ticks": len(clocks),
        **goal_metrics(p, sc),
        **_odometry_error(p, odom),
        **_odometry_error(p, fused, "fused_error_m"),
    }


def _odometry_error(p: np.ndarray, odom, name: str = "odometry_error_m") -> dict:
    """How far the gait's odometry (or vision's fused pose) was from the truth at its last
    message (the truth pose of the same stamp, or the nearest before it)."""
    if odom is None:
        return {}
    k = max(0, int(np.searchsorted(p[:, 0], odom[0] + 1e-9)) - 1)
    return {name: round(math.hypot(odom[1] - p[k, 1], odom[2] - p[k, 2]), 4)}


def _motion(p: np.ndarray) -> dict:
    """How far and how fast the robot walked, and where it ended."""
    t = p[:, 0]
    every = max(1, int(round(DISTANCE_SAMPLE_S / max(1e-6, np.median(np.diff(t))))))
    dec = p[::every]
    distance = float(np.sum(np.hypot(np.diff(dec[:, 1]), np.diff(dec[:, 2]))))
    span = float(t[-1] - t[0])
    half = p[t >= t[0] + span / 2]
    steady = float(np.hypot(*(half[-1, 1:3] - half[0, 1:3])) / max(1e-9, half[-1, 0] - half[0, 0]))
    return {
        "duration_s": round(span, 3),
        "distance_m": round(distance, 4),
        "displacement_m": round(float(np.hypot(*(p[-1, 1:3] - p[0, 1:3]))), 4),
        "mean_speed_mps": round(distance / max(span, 1e-9), 4),
        "steady_speed_mps": round(steady, 4),
        "final_pose": {
            "x": round(float(p[-1, 1]), 4),
            "y": round(float(p[-1, 2]), 4),
            "yaw_deg": round(math.degrees(p[-1, 6]), 2),
        },
    }


def _tilt_deg(p: np.ndarray) -> np.ndarray:
    """The body's tilt from upright at each pose, degrees."""
    return np.degrees(np.arccos(np.clip(np.cos(p[:, 4]) * np.cos(p[:, 5]), -1, 1)))


def _fell(p: np.ndarray, sc: Scenario, tilt: np.ndarray) -> bool:
    """Tipped over, or the body down on the ground."""
    clearance = np.array([z - ground_level(sc.terrain, x, y) for x, y, z in p[:, 1:4]])
    return bool(tilt.max() > FALL_TILT_DEG or clearance.min() < FALL_CLEARANCE)


def body_clearance(p: np.ndarray, sc: Scenario) -> float:
    """The least height of the body box's underside (a grid of points on it) above the
    ground or an obstacle's top under it, m, over the poses p: <= 0 is the body touching
    (an edge, a step, a block)."""
    sx, sy, sz = ROBOT.body_size
    u, v = np.meshgrid(np.linspace(-sx / 2, sx / 2, 7), np.linspace(-sy / 2, sy / 2, 3))
    under = np.stack([u.ravel(), v.ravel(), np.full(u.size, -sz / 2)], axis=-1)
    least = math.inf
    for row in p[:: max(1, len(p) // CLEARANCE_SAMPLES)]:
        pts = under @ rpy_matrix(row[4:7]).T + row[1:4]
        for x, y, z in pts:
            least = min(least, z - _top(sc, x, y))
    return float(least)


def _top(sc: Scenario, x: float, y: float) -> float:
    """The ground's height at (x, y), or the top of an obstacle standing there."""
    z = ground_level(sc.terrain, x, y)
    for ob in sc.obstacles:
        c, s = math.cos(math.radians(ob.yaw_deg)), math.sin(math.radians(ob.yaw_deg))
        dx, dy = x - ob.x, y - ob.y
        if abs(c * dx + s * dy) <= ob.size_x / 2 and abs(-s * dx + c * dy) <= ob.size_y / 2:
            z = max(z, ground_level(sc.terrain, ob.x, ob.y) + ob.height)
    return z


def _min_margin(ph: list) -> float | None:
    """The least stability margin the gait reported once initialised, m."""
    valid = [m[1] for m in ph if m[1] > NO_MARGIN + 1e-9]
    return round(min(valid), 4) if valid else None


def _real_time_factor(clocks: list) -> float:
    """Sim seconds per wall second over the run (0 without two clocks)."""
    if len(clocks) >= 2 and clocks[-1][1] > clocks[0][1]:
        return (clocks[-1][0] - clocks[0][0]) / (clocks[-1][1] - clocks[0][1])
    return 0.0


def goal_metrics(p: np.ndarray, sc: Scenario) -> dict:
    """Goal reached (and when), deviation from the straight path, clearance to obstacles."""
    out: dict = {}
    if sc.goal is not None:
        out.update(_goal(p, sc))
    if sc.obstacles:
        obs = _obstacle_clearances(p, sc)
        out["obstacles"] = obs
        out["min_clearance_m"] = min(o["min_clearance_m"] for o in obs)
    return out


def _goal(p: np.ndarray, sc: Scenario) -> dict:
    """Whether and when the goal was reached, and the farthest the robot strayed from the
    polyline start -> waypoints (or start -> goal)."""
    goal = sc.goal
    d = np.hypot(p[:, 1] - goal.x, p[:, 2] - goal.y)
    hit = np.nonzero(d < GOAL_TOLERANCE)[0]
    line = [(sc.start.x, sc.start.y)] + [(w.x, w.y) for w in (sc.path or [goal])]
    dev = [
        min(_point_segment_distance(x, y, a, b) for a, b in zip(line, line[1:], strict=False))
        for x, y in p[:: max(1, len(p) // DEVIATION_SAMPLES), 1:3]
    ]
    return {
        "goal_reached": bool(d[-1] < GOAL_TOLERANCE),
        "goal_distance_m": round(float(d[-1]), 4),
        "time_to_goal_s": round(float(p[hit[0], 0] - p[0, 0]), 3) if len(hit) else None,
        "max_deviation_m": round(float(max(dev)), 4),
    }


def _obstacle_clearances(p: np.ndarray, sc: Scenario) -> list[dict]:
    """Per obstacle, the least distance to it of the footprint (body and standing feet) and
    of the body alone."""
    fp = robot_footprint()
    bx, by = ROBOT.body_size[0] / 2, ROBOT.body_size[1] / 2
    body = [(bx, by), (-bx, by), (-bx, -by), (bx, -by)]
    poses = p[:: max(1, len(p) // CLEARANCE_SAMPLES)][:, [1, 2, 6]]

    def least(shape, box) -> float:
        return min(polygon_distance(transform(shape, x, y, yaw), box) for x, y, yaw in poses)

    obs = []
    for ob in sc.obstacles:
        box = list(ob.corners())
        obs.append(
            {
                "x": ob.x,
                "y": ob.y,
                "min_clearance_m": round(float(least(fp, box)), 4),
                "body_clearance_m": round(float(least(body, box)), 4),
            }
        )
    return obs


def _point_segment_distance(x: float, y: float, a, b) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    n = dx * dx + dy * dy
    t = 0.0 if n == 0 else max(0.0, min(1.0, ((x - a[0]) * dx + (y - a[1]) * dy) / n))
    return math.hypot(x - a[0] - t * dx, y - a[1] - t * dy)
