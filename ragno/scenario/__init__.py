"""Scenario files (docs/design.md §9): YAML experiments parsed and validated; errors name the line.

    name: slope-walk
    terrain: {kind: slope, angle_deg: 10, axis: x, friction: 1.0, softness: 0.0}
    start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
    gait: {type: tripod, step_height: 0.03}
    timeline:
      - {t: 0.0, velocity: {vx: 0.10, vy: 0.0, wz: 0.0}}
      - {t: 6.0, gait: {type: wave}}
    duration: 12.0

`load_scenario(path)` / `parse_scenario(text)` give a frozen `Scenario`; anything unknown
or out of range is a `ScenarioError` whose message starts with ``file:line:``. The full
format is docs/scenarios.md. The gait section is open for extension: its known keys live
in `GAIT_PARAMS` (add one with `register_gait_param`), every key is validated against it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

# MAX_* and FieldSpec are part of the scenario API, as users import them from here.
from ragno.scenario.located import (  # noqa: F401
    MAX_FILE_BYTES,
    MAX_VALUES,
    FieldSpec,
    ScenarioError,
    check_section,
    check_value,
    read_located,
)

GAIT_TYPES = ("tripod", "wave", "ripple", "auto")  # auto: chosen by the ground
ACTIONS = ("walk", "stand", "sit", "stop")
TERRAIN_KINDS = ("flat", "slope", "steps", "rough", "holes")
OBSTACLE_KINDS = ("box",)
AXES = ("x", "y", "-x", "-y")
MAX_DURATION = 24 * 3600.0
MAX_LINEAR_SPEED = 2.0  # m/s, as ragno.runtime.codec accepts on cmd/velocity
MAX_YAW_RATE = 10.0  # rad/s

# --------------------------------------------------------------------------- sections
_COMMON_TERRAIN = {
    "kind": FieldSpec("str", choices=TERRAIN_KINDS, required=True),
    "friction": FieldSpec("float", 0.01, 5.0, help="sliding friction coefficient"),
    "softness": FieldSpec("float", 0.0, 1.0, help="0 rigid .. 1 soft (solref/solimp)"),
    "extent": FieldSpec("float", 1.0, 100.0, help="side of the terrain square, m"),
}
TERRAIN_PARAMS: dict[str, dict[str, FieldSpec]] = {
    "flat": {},
    "slope": {
        "angle_deg": FieldSpec("float", -30.0, 30.0, required=True),
        "axis": FieldSpec("str", choices=AXES),
        "at": FieldSpec("float", -50.0, 50.0),
    },
    "steps": {
        "height": FieldSpec("float", -0.2, 0.2, required=True),
        "at_x": FieldSpec("floats", -50.0, 50.0, required=True),
    },
    "rough": {
        "amplitude": FieldSpec("float", 0.0, 0.1, required=True),
        "seed": FieldSpec("int", 0, 2**31 - 1),
        "scale": FieldSpec("float", 0.01, 2.0),
        "resolution": FieldSpec("float", 0.002, 0.1),
        "clear_radius": FieldSpec("float", 0.0, 2.0),
    },
    "holes": {
        "size": FieldSpec("float", 0.005, 1.0, required=True),
        "at_x": FieldSpec("floats", -50.0, 50.0, required=True),
        "at_y": FieldSpec("floats", -50.0, 50.0),
        "depth": FieldSpec("float", 0.005, 1.0),
    },
}
_START = {
    "x": FieldSpec("float", -50.0, 50.0),
    "y": FieldSpec("float", -50.0, 50.0),
    "yaw_deg": FieldSpec("float", -360.0, 360.0),
}
_VELOCITY = {
    "vx": FieldSpec("float", -MAX_LINEAR_SPEED, MAX_LINEAR_SPEED),
    "vy": FieldSpec("float", -MAX_LINEAR_SPEED, MAX_LINEAR_SPEED),
    "wz": FieldSpec("float", -MAX_YAW_RATE, MAX_YAW_RATE),
}
_GOAL = {
    "x": FieldSpec("float", -100.0, 100.0, required=True),
    "y": FieldSpec("float", -100.0, 100.0, required=True),
    "yaw_deg": FieldSpec("float", -360.0, 360.0),
}
# The gait section: `type` plus these parameters (ragno.msgs.GaitParams has the same
# names). The gait service owns their meaning; register new ones with register_gait_param.
GAIT_PARAMS: dict[str, FieldSpec] = {
    "step_height": FieldSpec("float", 0.0, 0.1, help="foot lift, m"),
    "stride": FieldSpec("float", 0.0, 0.2, help="maximum stride length, m"),
    "cycle_period": FieldSpec("float", 0.1, 20.0, help="gait cycle, s"),
    "duty_factor": FieldSpec("float", 0.05, 0.99, help="stance fraction of the cycle"),
    "body_height": FieldSpec("float", 0.0, 0.3, help="body origin above the ground, m"),
    "leveling": FieldSpec("bool", help="level roll/pitch on the inclinometer"),
    "climb": FieldSpec("bool", help="step over edges, feel down for ground (top-level gait only)"),
}
START_ONLY_GAIT_PARAMS = ("climb",)  # gait service settings at start, not in cmd/gait


_OBSTACLE = {
    "kind": FieldSpec("str", choices=OBSTACLE_KINDS, required=True),
    "x": FieldSpec("float", -50.0, 50.0, required=True, help="centre, world m"),
    "y": FieldSpec("float", -50.0, 50.0, required=True),
    "size_x": FieldSpec("float", 0.01, 10.0, required=True, help="side along x (before yaw), m"),
    "size_y": FieldSpec("float", 0.01, 10.0, required=True),
    "height": FieldSpec("float", 0.005, 2.0, help="above the ground, m (default 0.15)"),
    "yaw_deg": FieldSpec("float", -360.0, 360.0),
}
_WAYPOINT = {
    "x": FieldSpec("float", -100.0, 100.0, required=True),
    "y": FieldSpec("float", -100.0, 100.0, required=True),
    "yaw_deg": FieldSpec("float", -360.0, 360.0),
}
MAX_OBSTACLES = 100
MAX_WAYPOINTS = 1000


def register_gait_param(name: str, spec: FieldSpec) -> None:
    """Make `name` a known gait parameter (for the gait service; call before parsing)."""
    if name == "type":
        raise ValueError("'type' is the gait type, not a parameter")
    GAIT_PARAMS[name] = spec


@dataclass(frozen=True)
class Obstacle:
    """A solid block standing on the ground (world frame; docs/scenarios.md, Obstacles)."""

    x: float
    y: float
    size_x: float
    size_y: float
    height: float = 0.15
    yaw_deg: float = 0.0
    kind: str = "box"
    line: int = 0

    def corners(self) -> tuple[tuple[float, float], ...]:
        """The four corners of its footprint, world (x, y), counter-clockwise."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        hx, hy = self.size_x / 2, self.size_y / 2
        return tuple(
            (self.x + c * u - s * v, self.y + s * u + c * v)
            for u, v in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))
        )


@dataclass(frozen=True)
class Terrain:
    """The ground. Only the fields of `kind` matter; docs/scenarios.md describes each."""

    kind: str = "flat"
    friction: float = 1.0
    softness: float = 0.0
    extent: float = 20.0
    angle_deg: float = 0.0  # slope: inclination
    axis: str = "x"  # slope: the ground rises along this direction
    at: float | None = None  # slope: where the ramp starts (None: slope everywhere)
    height: float = 0.0  # steps: rise per step (negative: steps down)
    at_x: tuple[float, ...] = ()  # steps: edge positions; holes: hole centres
    amplitude: float = 0.0  # rough: peak-to-peak height
    seed: int = 0  # rough: heightfield seed
    scale: float = 0.08  # rough: feature size, m
    resolution: float = 0.01  # rough: heightfield cell, m
    clear_radius: float = 0.0  # rough: flat disc around the start, m
    size: float = 0.0  # holes: side of the square hole
    at_y: tuple[float, ...] = (0.0,)  # holes: y of the hole centres (one, or one per at_x)
    depth: float = 0.1  # holes: depth
    # The scenario's top-level `obstacles:` (static world geometry, built with the ground).
    obstacles: tuple[Obstacle, ...] = ()


def ground_level(terrain: Terrain, x: float, y: float) -> float:
    """Height of the ground under (x, y), obstacles aside (rough and holes: their mean level)."""
    if terrain.kind == "slope":
        d = {"x": (1, 0), "-x": (-1, 0), "y": (0, 1), "-y": (0, -1)}[terrain.axis]
        s = d[0] * x + d[1] * y
        if terrain.at is not None:  # flat up to `at`, then the slope, rising or falling
            s = max(0.0, s - terrain.at)
        return math.tan(math.radians(terrain.angle_deg)) * s
    if terrain.kind == "steps":
        return terrain.height * sum(1 for e in terrain.at_x if x >= e)
    return 0.0


@dataclass(frozen=True)
class Start:
    x: float = 0.0
    y: float = 0.0
    yaw_deg: float = 0.0


@dataclass(frozen=True)
class Velocity:
    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0


@dataclass(frozen=True)
class Gait:
    """A gait type and its parameters (only the keys the file set)."""

    type: str | None = "tripod"
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Goal:
    x: float
    y: float
    yaw_deg: float | None = None


@dataclass(frozen=True)
class Waypoint:
    x: float
    y: float
    yaw_deg: float | None = None


@dataclass(frozen=True)
class Event:
    """One timeline entry: at `t` (s, sim time) the commands that are set."""

    t: float
    velocity: Velocity | None = None
    gait: Gait | None = None
    action: str | None = None
    goal: Goal | None = None
    line: int = 0


@dataclass(frozen=True)
class Commanded:
    """What the timeline asks for at some time (the latest value of each command)."""

    velocity: Velocity
    gait: Gait
    action: str
    goal: Goal | None


@dataclass(frozen=True)
class Scenario:
    name: str
    duration: float
    terrain: Terrain = field(default_factory=Terrain)
    start: Start = field(default_factory=Start)
    gait: Gait = field(default_factory=Gait)
    timeline: tuple[Event, ...] = ()
    description: str = ""
    seed: int = 0
    path: tuple[Waypoint, ...] = ()  # world-frame waypoints for the planner, sent at t = 0
    source: str = "<string>"

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return self.terrain.obstacles

    @property
    def goal(self) -> Waypoint | Goal | None:
        """Where the robot is sent last: the path's end or the timeline's last goal."""
        goals = [ev.goal for ev in self.timeline if ev.goal is not None]
        return goals[-1] if goals else (self.path[-1] if self.path else None)

    def commanded_at(self, t: float) -> Commanded:
        """The commands in force at sim time t: the initial gait, then each event up to t."""
        vel, action, goal = Velocity(), "walk", None
        params = dict(self.gait.params)
        gtype = self.gait.type
        for ev in self.timeline:
            if ev.t > t:
                break
            vel = ev.velocity or vel
            action = ev.action or action
            goal = ev.goal or goal
            if ev.gait is not None:
                gtype = ev.gait.type or gtype
                params.update(ev.gait.params)
        return Commanded(vel, Gait(gtype, params), action, goal)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _gait(doc, what: str, source: str, line: int, need_type: bool) -> Gait:
    specs = {"type": FieldSpec("str", choices=GAIT_TYPES, required=need_type), **GAIT_PARAMS}
    vals = check_section(doc, specs, what, source, line)
    for k in START_ONLY_GAIT_PARAMS:
        if not need_type and k in vals:
            raise ScenarioError(
                source, doc.lines.get(k, line), f"{what}: {k} is set in the top-level gait only"
            )
    gtype = vals.pop("type", None)
    if not need_type and gtype is None and not vals:
        raise ScenarioError(source, line, f"{what} is empty")
    return Gait(gtype, vals)


def _terrain(doc, source: str, line: int) -> Terrain:
    if not isinstance(doc, dict):
        raise ScenarioError(source, line, "terrain must be a mapping with a kind")
    kind = doc.get("kind")
    if kind not in TERRAIN_KINDS:
        kl = doc.lines.get("kind", doc.line)
        raise ScenarioError(
            source, kl, f"terrain.kind: {kind!r} is not one of {', '.join(TERRAIN_KINDS)}"
        )
    vals = check_section(
        doc, {**_COMMON_TERRAIN, **TERRAIN_PARAMS[kind]}, f"terrain ({kind})", source, line
    )
    if kind == "steps":
        xs = vals["at_x"]
        if any(b <= a for a, b in zip(xs, xs[1:], strict=False)):
            raise ScenarioError(source, doc.lines["at_x"], "terrain.at_x: step edges must increase")
    if kind == "holes":
        ys = vals.get("at_y", (0.0,))
        if len(ys) not in (1, len(vals["at_x"])):
            raise ScenarioError(
                source,
                doc.lines["at_y"],
                f"terrain.at_y: one value or one per hole ({len(vals['at_x'])}), not {len(ys)}",
            )
    return Terrain(**vals)


_EVENT_KEYS = ("t", "velocity", "gait", "action", "goal")
_EVENT_T = FieldSpec("float", 0.0, MAX_DURATION, required=True)


def _timeline(doc, duration: float, source: str, line: int) -> tuple[Event, ...]:
    if not isinstance(doc, list):
        raise ScenarioError(source, line, "timeline must be a list of events")
    events, last_t = [], 0.0
    for item, iline in zip(doc, doc.lines, strict=True):
        _check_event_keys(item, source, iline)
        t = _event_time(item, last_t, duration, source)
        last_t = t
        events.append(Event(t=t, line=item.line, **_event_changes(item, source)))
    return tuple(events)


def _check_event_keys(item, source: str, iline: int) -> None:
    if not isinstance(item, dict):
        raise ScenarioError(
            source,
            iline,
            "a timeline event is a mapping with t and velocity, gait, action or goal",
        )
    for key in item:
        if key not in _EVENT_KEYS:
            raise ScenarioError(
                source,
                item.lines[key],
                f"unknown key {key!r} in a timeline event; known: {', '.join(_EVENT_KEYS)}",
            )
    if "t" not in item:
        raise ScenarioError(source, item.line, "a timeline event needs t")


def _event_time(item, last_t: float, duration: float, source: str) -> float:
    """The event's t: in time order after `last_t`, within the scenario's duration."""
    t = check_value(_EVENT_T, item["t"], lambda i=item: (i.lines["t"], source), "t")
    if t < last_t:
        raise ScenarioError(
            source,
            item.lines["t"],
            f"t: {t} is before the previous event ({last_t}); events must be in time order",
        )
    if t > duration:
        raise ScenarioError(
            source, item.lines["t"], f"t: {t} is after the end of the scenario ({duration})"
        )
    return t


def _event_changes(item, source: str) -> dict[str, Any]:
    """What the event sets (velocity, gait, action, goal): at least one of them."""
    kw: dict[str, Any] = {}
    if "velocity" in item:
        kw["velocity"] = Velocity(
            **check_section(item["velocity"], _VELOCITY, "velocity", source, item.lines["velocity"])
        )
    if "gait" in item:
        kw["gait"] = _gait(item["gait"], "gait", source, item.lines["gait"], False)
    if "action" in item:
        kw["action"] = check_value(
            FieldSpec("str", choices=ACTIONS),
            item["action"],
            lambda i=item: (i.lines["action"], source),
            "action",
        )
    if "goal" in item:
        kw["goal"] = Goal(**check_section(item["goal"], _GOAL, "goal", source, item.lines["goal"]))
    if not kw:
        raise ScenarioError(
            source, item.line, "a timeline event needs velocity, gait, action or goal besides t"
        )
    return kw


def _list(doc, what: str, source: str, line: int, most: int) -> list[tuple[Any, int]]:
    if not isinstance(doc, list):
        raise ScenarioError(source, line, f"{what} must be a list")
    if not doc:
        raise ScenarioError(source, line, f"{what} is empty (leave it out instead)")
    if len(doc) > most:
        raise ScenarioError(source, line, f"{what}: {len(doc)} entries, at most {most}")
    return list(zip(doc, doc.lines, strict=True))


def _obstacles(doc, source: str, line: int) -> tuple[Obstacle, ...]:
    out = []
    for k, (item, iline) in enumerate(_list(doc, "obstacles", source, line, MAX_OBSTACLES)):
        vals = check_section(item, _OBSTACLE, f"obstacles[{k}]", source, iline)
        out.append(Obstacle(**vals, line=getattr(item, "line", iline)))
    return tuple(out)


def _path(doc, source: str, line: int) -> tuple[Waypoint, ...]:
    return tuple(
        Waypoint(**check_section(item, _WAYPOINT, f"path[{k}]", source, iline))
        for k, (item, iline) in enumerate(_list(doc, "path", source, line, MAX_WAYPOINTS))
    )


_TOP = (
    "name",
    "description",
    "terrain",
    "start",
    "gait",
    "timeline",
    "duration",
    "seed",
    "obstacles",
    "path",
)


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """YAML text -> validated Scenario (ScenarioError names source:line on any problem)."""
    doc = read_located(text, source)
    if not isinstance(doc, dict):
        raise ScenarioError(
            source,
            getattr(doc, "line", 1),
            "a scenario is a mapping (name:, terrain:, duration: ...)",
        )
    for key in doc:
        if key not in _TOP:
            raise ScenarioError(
                source, doc.lines[key], f"unknown key {key!r}; known: {', '.join(_TOP)}"
            )

    # The top level is checked key by key so each error has the key's own line.
    def top(key: str, spec: FieldSpec):
        if key not in doc:
            if spec.required:
                raise ScenarioError(source, doc.line, f"the scenario needs {key!r}")
            return None
        return check_value(spec, doc[key], lambda: (doc.lines[key], source), key)

    name = top("name", FieldSpec("str", required=True))
    duration = top("duration", FieldSpec("float", 0.0, MAX_DURATION, required=True))
    if duration <= 0:
        raise ScenarioError(source, doc.lines["duration"], "duration: must be above 0")
    kw: dict[str, Any] = {"name": name, "duration": duration, "source": source}
    if "description" in doc:
        kw["description"] = top("description", FieldSpec("str"))
    if "seed" in doc:
        kw["seed"] = top("seed", FieldSpec("int", 0, 2**31 - 1))
    if "terrain" in doc:
        kw["terrain"] = _terrain(doc["terrain"], source, doc.lines["terrain"])
    if "start" in doc:
        kw["start"] = Start(
            **check_section(doc["start"], _START, "start", source, doc.lines["start"])
        )
    if "gait" in doc:
        kw["gait"] = _gait(doc["gait"], "gait", source, doc.lines["gait"], True)
    if "timeline" in doc and doc["timeline"] is not None:
        kw["timeline"] = _timeline(doc["timeline"], duration, source, doc.lines["timeline"])
    if "obstacles" in doc:
        obstacles = _obstacles(doc["obstacles"], source, doc.lines["obstacles"])
        kw["terrain"] = replace(kw.get("terrain", Terrain()), obstacles=obstacles)
    if "path" in doc:
        kw["path"] = _path(doc["path"], source, doc.lines["path"])
    return Scenario(**kw)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; a missing file is a ScenarioError too."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(str(p), None, "no such scenario file")
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError(
                str(p), None, f"{size} bytes: a scenario is at most {MAX_FILE_BYTES} bytes"
            )
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(p), None, f"cannot read it ({exc})") from None
    return parse_scenario(text, str(p))
