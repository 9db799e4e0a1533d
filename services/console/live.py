"""What the page shows live: pose, trail, feet, support polygon, map, gait, events, health.

The Zenoh callbacks only keep the latest message of each key (and append to the trail
and the event list); `snapshot()` turns them into one JSON-ready dict at the page's rate,
so the 50 Hz keys cost a store each, not a computation.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

import numpy as np
import zenoh

from ragno.msgs import GaitType, Health, ReflexEvent, keys
from ragno.msgs.stamps import stamp_s
from ragno.robot import kinematics, stability
from ragno.robot.geometry import LEG_NAMES

TRAIL_LEN = 600  # poses kept in the trail
TRAIL_STEP_M = 0.01  # a new trail point once the body moved this far
EVENTS_KEPT = 30
STALE_S = 1.0  # a robot key older than this is shown as stale
MAP_OCCUPIED, MAP_UNKNOWN = 127, 255  # planner/map bytes: above 127 occupied, 255 unseen
MAP_CELLS = 4000  # occupied cells sent to the page at most
GAIT_NAMES = {
    GaitType.GAIT_TRIPOD: "tripod",
    GaitType.GAIT_RIPPLE: "ripple",
    GaitType.GAIT_WAVE: "wave",
}
HEALTH_STATES = {v: k.removeprefix("STATE_").lower() for k, v in Health.State.items()}


def _r(v: float, nd: int = 4) -> float | None:
    return round(float(v), nd) if math.isfinite(v) else None


class LiveState:
    """The latest of each key the page shows. Callbacks may run on any thread."""

    def __init__(self, pose_source: str = "auto"):
        self.pose_source = pose_source  # auto (truth if any), truth, odometry
        self._lock = threading.Lock()
        self._latest: dict[str, tuple[object, float]] = {}
        self.trail: deque = deque(maxlen=TRAIL_LEN)
        self.events: deque = deque(maxlen=EVENTS_KEPT)
        self.health: dict[str, tuple[Health, float]] = {}
        self.alive: set[str] = set()  # liveliness tokens seen (alive/<service>)
        self.frames = 0  # camera frames seen

    # ------------------------------------------------------------------ callbacks
    def keep(self, name: str):
        """A callback storing the message as the latest `name`."""

        def on(msg) -> None:
            with self._lock:
                self._latest[name] = (msg, time.monotonic())

        return on

    def on_pose(self, source: str):
        """A pose callback: truth or odometry, kept and (for the shown source) trailed."""
        keep = self.keep(source)

        def on(msg) -> None:
            keep(msg)
            if source == self._pose_name():
                with self._lock:
                    last = self.trail[-1] if self.trail else None
                    if last is None or math.hypot(msg.x - last[0], msg.y - last[1]) >= TRAIL_STEP_M:
                        self.trail.append((msg.x, msg.y))

        return on

    def on_reflex(self, msg) -> None:
        kind = ReflexEvent.Kind.Name(msg.kind).removeprefix("KIND_").lower()
        with self._lock:
            self.events.append(
                {
                    "t": _r(stamp_s(msg), 3),
                    "leg": LEG_NAMES[msg.leg % 6],
                    "kind": kind,
                    "detail": msg.detail,
                }
            )

    def on_health(self, msg) -> None:
        with self._lock:
            self.health[msg.service] = (msg, time.monotonic())

    def on_alive(self, sample) -> None:
        """A liveliness sample of alive/<service>: PUT appears, DELETE is gone."""
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(name)
            else:
                self.alive.discard(name)

    def note(self, text: str, t: float | None = None) -> None:
        """An event of the console's own (a short step's result, an e-stop) in the list."""
        with self._lock:
            self.events.append(
                {"t": _r(t, 3) if t is not None else None, "kind": "console", "detail": text}
            )

    def subscribe(self, node, send_frame) -> None:
        """The keys the page shows, on `node`; camera frames go to `send_frame(header,
        jpeg)` as they come."""
        for spec, name in (
            (keys.STATE_JOINTS, "joints"),
            (keys.STATE_CONTACTS, "contacts"),
            (keys.GAIT_PHASE, "phase"),
            (keys.SIM_CLOCK, "clock"),
            (keys.OBSTACLES, "obstacles"),
            (keys.PATH, "path"),
            (keys.MAP, "map"),
        ):
            node.subscribe(spec, self.keep(name))
        node.subscribe(keys.TRUTH_POSE, self.on_pose("truth"))
        node.subscribe(keys.STATE_ODOM, self.on_pose("odometry"))
        node.subscribe(keys.REFLEX_EVENTS, self.on_reflex)
        node.subscribe(keys.HEALTH, self.on_health)
        node.session.liveliness().declare_subscriber(
            keys.ALIVE.wildcard(node.robot), self.on_alive, history=True
        )

        def on_frame(msg) -> None:
            self.frames += 1
            stamp = msg.timestamp.seconds + msg.timestamp.nanos * 1e-9
            send_frame({"n": self.frames, "stamp": stamp, "format": msg.format}, msg.data)

        node.subscribe(keys.CAMERA_IMAGE, on_frame)

    # ------------------------------------------------------------------ reading
    def _pose_name(self) -> str:
        if self.pose_source != "auto":
            return self.pose_source
        return "truth" if "truth" in self._latest else "odometry"

    def get(self, name: str, max_age: float | None = None):
        with self._lock:
            item = self._latest.get(name)
        if item is None or (max_age is not None and time.monotonic() - item[1] > max_age):
            return None
        return item[0]

    def pose(self) -> tuple[float, float, float] | None:
        """(x, y, yaw) of the shown pose source, None without one."""
        msg = self.get(self._pose_name())
        return None if msg is None else (msg.x, msg.y, msg.yaw)

    def sim_time(self) -> float | None:
        """The sim's time now: its last clock, extrapolated since it arrived (real time)."""
        with self._lock:
            item = self._latest.get("clock")
        if item is None:
            return None
        msg, at = item
        return msg.sim_time if msg.lockstep else msg.sim_time + (time.monotonic() - at)

    def lockstep(self) -> bool:
        clock = self.get("clock")
        return bool(clock is not None and clock.lockstep)

    def snapshot(self) -> dict:
        """Everything the page draws, as plain JSON values."""
        now = time.monotonic()
        with self._lock:
            latest = dict(self._latest)
            trail = list(self.trail)
            events = list(self.events)
            health = dict(self.health)
            alive = set(self.alive)
        out: dict = {"type": "state", "pose_source": self._pose_name()}
        pose_item = latest.get(self._pose_name())
        pose = pose_item[0] if pose_item else None
        if pose is not None:
            out["pose"] = {
                "x": _r(pose.x),
                "y": _r(pose.y),
                "yaw": _r(pose.yaw),
                "stale": now - pose_item[1] > STALE_S,
            }
        out["trail"] = [[_r(x, 3), _r(y, 3)] for x, y in trail]
        out.update(self._robot(latest, pose, now))
        out.update(self._gait(latest))
        out["obstacles"] = self._obstacles(latest, pose)
        out["map"] = self._map(latest)
        path = latest.get("path")
        out["path"] = [[_r(w.x, 3), _r(w.y, 3)] for w in path[0].waypoints] if path else []
        out["events"] = events
        out["services"] = {}
        for name in sorted(alive | set(health)):
            h, at = health.get(name, (None, -math.inf))
            out["services"][name] = {
                "alive": name in alive,
                "state": HEALTH_STATES.get(h.state, "?") if h else "?",
                "health_age_s": _r(now - at, 1),
                "detail": h.detail if h else "",
            }
        clock = latest.get("clock")
        if clock is not None:
            c = clock[0]
            out["clock"] = {
                "sim_time": _r(c.sim_time, 3),
                "lockstep": c.lockstep,
                "rtf": _r(c.rtf, 2),
            }
        return out

    def _robot(self, latest: dict, pose, now: float) -> dict:
        """Feet, contacts, support polygon and the robot's health from state/joints."""
        joints = latest.get("joints")
        if joints is None:
            return {"robot": None}
        js, at = joints
        contacts = latest.get("contacts")
        contact = list(contacts[0].contact) if contacts else [True] * 6
        out = {
            "robot": {
                "watchdog": js.watchdog_tripped,
                "current_a": _r(js.supply_current_a, 2),
                "blocked": [bool(b) for b in js.blocked],
                "rejected": int(js.commands_rejected),
                "age_s": _r(now - at, 2),
            }
        }
        if pose is None or len(js.position) != 18:
            return out
        feet = kinematics.feet_body(np.asarray(js.position))[:, :2]
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        world = feet @ np.array([[c, s], [-s, c]]) + [pose.x, pose.y]
        down = np.asarray(contact[:6], dtype=bool) if len(contact) >= 6 else np.ones(6, bool)
        poly = stability.support_polygon(world, down) if down.sum() >= 3 else np.zeros((0, 2))
        out["feet"] = [[_r(x, 3), _r(y, 3), bool(d)] for (x, y), d in zip(world, down, strict=True)]
        out["support"] = [[_r(x, 3), _r(y, 3)] for x, y in poly]
        return out

    @staticmethod
    def _gait(latest: dict) -> dict:
        phase = latest.get("phase")
        if phase is None:
            return {"gait": None}
        ph = phase[0]
        return {
            "gait": {
                "name": GAIT_NAMES.get(ph.gait, "?"),
                "margin": _r(ph.stability_margin),
                "transitioning": ph.transitioning,
                "clamp": ph.clamp_reason,
                "legs": [[bool(leg.swing), _r(leg.phase, 3)] for leg in ph.legs],
            }
        }

    @staticmethod
    def _map(latest: dict) -> dict | None:
        """planner/map's occupied cells: world centres, a cell's size, which are climbable."""
        item = latest.get("map")
        if item is None:
            return None
        g = item[0]
        occ = np.frombuffer(g.occupancy, np.uint8).reshape(g.height, g.width)
        rows, cols = np.nonzero((occ > MAP_OCCUPIED) & (occ != MAP_UNKNOWN))
        rows, cols = rows[:MAP_CELLS], cols[:MAP_CELLS]
        low = np.zeros(len(rows), bool)
        if len(g.climbable) == g.width * g.height:
            low = np.frombuffer(g.climbable, np.uint8).reshape(g.height, g.width)[rows, cols] > 0
        res = g.resolution
        return {
            "cell": res,
            "cells": [
                [_r(g.origin_x + (c + 0.5) * res, 3), _r(g.origin_y + (r + 0.5) * res, 3), int(k)]
                for r, c, k in zip(rows.tolist(), cols.tolist(), low.tolist(), strict=True)
            ],
        }

    @staticmethod
    def _obstacles(latest: dict, pose) -> list:
        """vision/obstacles (body frame) on the map (world), as segments of their width."""
        obs = latest.get("obstacles")
        if obs is None or pose is None or time.monotonic() - obs[1] > STALE_S:
            return []
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        out = []
        for o in obs[0].obstacles:
            out.append(
                [
                    _r(pose.x + c * o.x - s * o.y, 3),
                    _r(pose.y + s * o.x + c * o.y, 3),
                    _r(o.width, 3),
                ]
            )
        return out
