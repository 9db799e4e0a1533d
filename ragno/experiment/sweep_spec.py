"""Sweep spec files (docs/sweeps.md): a base scenario, the parameters to vary, the cases.

    name: gaits-on-soft-ground
    base: ../scenarios/walk-tripod.yaml      # relative to this file
    set: {duration: 4}                       # fixed changes to the base (optional)
    grid:                                    # every combination
      gait: [tripod, ripple, wave]
      friction: [0.2, 0.6, 1.0]
    cases:                                   # and/or listed cases (crossed with the grid)
      - {softness: 0.0}
      - {softness: 0.8, speed: 0.05}
    timeout: 120                             # wall s per case (optional)
    plot: [steady_speed_mps, min_stability_margin_m]

`load_spec(path)` gives a `SweepSpec` whose `cases` are the scenario documents of every
case, each validated by `ragno.scenario.parse_scenario`; anything wrong is a `SpecError`
naming the file and the field (`grid.friction`, `cases[2].speed`, ...).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ragno.config import ConfigError
from ragno.experiment.runner import gait_flags
from ragno.scenario import GAIT_TYPES, ScenarioError, load_scenario, parse_scenario

SPEC_KEYS = ("name", "description", "base", "set", "grid", "cases", "timeout", "plot")
MAX_CASES = 10_000  # a typo such as 100 values x 100 x 100 is refused, not run for days
DEFAULT_PLOT = ("steady_speed_mps", "min_stability_margin_m", "max_tilt_deg")
# The table's numeric columns (sweep_table.flatten of `ragno run`'s metrics), for `plot`.
PLOTTABLE = (
    "duration_s",
    "distance_m",
    "displacement_m",
    "mean_speed_mps",
    "steady_speed_mps",
    "final_x_m",
    "final_y_m",
    "final_yaw_deg",
    "max_tilt_deg",
    "steady_tilt_deg",
    "min_stability_margin_m",
    "gait_switches",
    "rtf",
    "supply_current_a",
    "ticks",
    "goal_distance_m",
    "time_to_goal_s",
    "max_deviation_m",
    "min_clearance_m",
    "wall_s",
)
# Parameters by name: where each goes in the scenario (docs/sweeps.md). Dotted names
# (`terrain.amplitude`, `gait.cycle_period`, `start.yaw_deg`) set that key directly.
NAMED = {
    "gait": "the initial gait (gait.type)",
    "friction": "terrain.friction",
    "softness": "terrain.softness",
    "slope_deg": "the ground becomes a slope of this angle (terrain.angle_deg)",
    "step_m": "terrain.height of a steps terrain (the base must have steps)",
    "speed": "the linear speed of every timeline velocity that moves, direction kept",
    "seed": "the sim's noise seed",
    "duration": "the scenario's duration, s",
}
DOTTED_SECTIONS = ("terrain", "gait", "start")


class SpecError(ValueError):
    """A sweep spec that cannot be run; str() names the file and the field."""

    def __init__(self, source: str, where: str, message: str):
        self.source, self.where, self.message = source, where, message
        super().__init__(f"{source}: {where}: {message}" if where else f"{source}: {message}")


@dataclass(frozen=True)
class Case:
    """One run of the sweep: its parameters and the scenario they make."""

    index: int
    params: dict[str, Any]
    scenario: dict[str, Any]
    text: str  # the scenario as YAML, what `ragno run` gets
    id: str  # from the scenario's content: the same case in another sweep has the same id

    def label(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.params.items()) or "base"


@dataclass
class SweepSpec:
    name: str
    source: str
    base: Path
    params: list[str]  # every swept parameter, in spec order
    cases: list[Case]
    timeout: float | None = None
    plot: tuple[str, ...] = DEFAULT_PLOT
    description: str = ""
    raw: dict = field(default_factory=dict)


def load_spec(path: str | Path) -> SweepSpec:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(str(path), "", f"cannot read: {exc.strerror}") from None
    return parse_spec(text, str(path), base_dir=path.resolve().parent)


def parse_spec(text: str, source: str = "<spec>", base_dir: Path | None = None) -> SweepSpec:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SpecError(source, "", f"not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise SpecError(source, "", "a sweep spec is a mapping (name, base, grid or cases, ...)")
    unknown = [k for k in doc if k not in SPEC_KEYS]
    if unknown:
        raise SpecError(source, str(unknown[0]), f"unknown key; known: {', '.join(SPEC_KEYS)}")
    name = _name(doc, source)
    base = _base(doc, source, base_dir or Path.cwd())
    base_doc = yaml.safe_load(base.read_text())
    fixed = _mapping(doc.get("set", {}), "set", source)
    for k, v in fixed.items():
        _apply(base_doc, k, v, source, f"set.{k}")
    grid = _grid(doc.get("grid"), source)
    listed = _listed(doc.get("cases"), source)
    if not grid and not listed:
        raise SpecError(source, "grid", "nothing to vary: give a grid, a list of cases, or both")
    params = _param_names(grid, listed, source)
    combos = _combinations(grid, listed, source)
    cases = [_case(i, p, base_doc, o, source) for i, (p, o) in enumerate(combos)]
    seen: dict[str, int] = {}
    for c in cases:
        if c.id in seen:
            raise SpecError(
                source,
                "cases",
                f"case {c.index} ({c.label()}) is the same scenario as case "
                f"{seen[c.id]}: remove one",
            )
        seen[c.id] = c.index
    return SweepSpec(
        name=name,
        source=source,
        base=base,
        params=params,
        cases=cases,
        timeout=_timeout(doc.get("timeout"), source),
        plot=_plot(doc.get("plot"), source),
        description=str(doc.get("description", "")),
        raw=doc,
    )


# --------------------------------------------------------------------------- fields
def _name(doc: dict, source: str) -> str:
    name = doc.get("name")
    if not isinstance(name, str) or not name.strip():
        raise SpecError(source, "name", "required: a short name for the sweep")
    return name


def _base(doc: dict, source: str, base_dir: Path) -> Path:
    raw = doc.get("base")
    if not isinstance(raw, str) or not raw.strip():
        raise SpecError(source, "base", "required: the base scenario file, relative to the spec")
    path = (base_dir / raw).resolve()
    if not path.is_file():
        raise SpecError(source, "base", f"no scenario file {path}")
    try:
        load_scenario(path)
    except ScenarioError as exc:
        raise SpecError(source, "base", f"the base scenario is not valid: {exc}") from None
    return path


def _mapping(raw, where: str, source: str) -> dict:
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise SpecError(source, where, "must be a mapping of parameter: value")
    for k in raw:
        _check_param(k, source, f"{where}.{k}")
    return raw


def _grid(raw, source: str) -> dict[str, list]:
    grid = _mapping(raw, "grid", source)
    out = {}
    for k, vals in grid.items():
        vals = vals if isinstance(vals, list) else [vals]
        if not vals:
            raise SpecError(source, f"grid.{k}", "an empty list: give at least one value")
        if len({json.dumps(v, sort_keys=True) for v in vals}) != len(vals):
            raise SpecError(source, f"grid.{k}", f"a value appears twice in {vals}")
        out[k] = vals
    return out


def _listed(raw, source: str) -> list[dict]:
    if raw is None:
        return []
    if not isinstance(raw, list) or not raw:
        raise SpecError(source, "cases", "must be a non-empty list of mappings")
    return [_mapping(c, f"cases[{i}]", source) for i, c in enumerate(raw)]


def _check_param(name, source: str, where: str) -> None:
    if not isinstance(name, str):
        raise SpecError(source, where, f"{name!r} is not a parameter name")
    section, _, key = name.partition(".")
    if key and section in DOTTED_SECTIONS:
        return
    if name not in NAMED:
        raise SpecError(
            source,
            where,
            f"unknown parameter {name!r}; known: {', '.join(NAMED)}, or "
            f"{'/'.join(DOTTED_SECTIONS)}.KEY for any scenario key",
        )


def _param_names(grid: dict, listed: list[dict], source: str) -> list[str]:
    names = list(grid)
    for i, c in enumerate(listed):
        for k in c:
            if k in grid:
                raise SpecError(source, f"cases[{i}].{k}", "is also in the grid: vary it in one")
            if k not in names:
                names.append(k)
    return names


def _combinations(grid: dict, listed: list[dict], source: str):
    """(params, origin of each) for every case: each listed case crossed with the grid."""
    points = [dict(zip(grid, vals, strict=True)) for vals in itertools.product(*grid.values())]
    n = len(points) * max(1, len(listed))
    if n > MAX_CASES:
        raise SpecError(source, "grid", f"{n} cases: at most {MAX_CASES} in one sweep")
    out = []
    for i, c in enumerate(listed or [{}]):
        origins = {**{k: f"cases[{i}].{k}" for k in c}, **{k: f"grid.{k}" for k in grid}}
        out.extend(({**c, **p}, origins) for p in points)
    return out


def _timeout(raw, source: str) -> float | None:
    if raw is None:
        return None
    if isinstance(raw, bool) or not isinstance(raw, int | float) or not raw > 0:
        raise SpecError(source, "timeout", f"{raw!r} is not a positive number of seconds")
    return float(raw)


def _plot(raw, source: str) -> tuple[str, ...]:
    if raw is None:
        return DEFAULT_PLOT
    if not isinstance(raw, list) or not all(isinstance(m, str) for m in raw):
        raise SpecError(source, "plot", "must be a list of metric names")
    for i, m in enumerate(raw):
        if m not in PLOTTABLE:
            raise SpecError(
                source, f"plot[{i}]", f"{m!r} is no metric; known: {', '.join(PLOTTABLE)}"
            )
    return tuple(raw)


# ---------------------------------------------------------------------- applying
def _case(index: int, params: dict, base_doc: dict, origins: dict, source: str) -> Case:
    doc = copy.deepcopy(base_doc)
    for k, v in params.items():
        _apply(doc, k, v, source, origins[k])
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    problem = _invalid(text)
    if problem:
        label = ", ".join(f"{k}={v}" for k, v in params.items())
        raise SpecError(
            source,
            _culprit(params, base_doc, origins, source),
            f"case {index} ({label}) is not a valid scenario: {problem}",
        )
    digest = hashlib.sha1(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:10]
    return Case(index=index, params=dict(params), scenario=doc, text=text, id=digest)


def _invalid(text: str) -> str | None:
    """Why the scenario `text` cannot run (the scenario format, the gait's settings)."""
    try:
        gait_flags(parse_scenario(text, "case"))
    except ScenarioError as exc:
        return exc.message
    except ConfigError as exc:
        return str(exc).removeprefix("case: ")
    return None


def _culprit(params: dict, base_doc: dict, origins: dict, source: str) -> str:
    """The spec field of the first parameter that alone makes the base invalid (else all)."""
    for k, v in params.items():
        doc = copy.deepcopy(base_doc)
        _apply(doc, k, v, source, origins[k])
        if _invalid(yaml.safe_dump(doc, sort_keys=False)):
            return origins[k]
    return ", ".join(origins[k] for k in params)


def _apply(doc: dict, name: str, value, source: str, where: str) -> None:
    """Set parameter `name` to `value` in the scenario document `doc`."""
    terrain = doc.setdefault("terrain", {"kind": "flat"})
    if name == "gait":
        if value not in GAIT_TYPES:
            raise SpecError(source, where, f"{value!r} is not one of {', '.join(GAIT_TYPES)}")
        doc.setdefault("gait", {})["type"] = value
    elif name in ("friction", "softness"):
        terrain[name] = value
    elif name == "slope_deg":
        if terrain.get("kind") != "slope":
            keep = {k: terrain[k] for k in ("friction", "softness", "extent") if k in terrain}
            terrain.clear()
            terrain.update(kind="slope", **keep)
        terrain["angle_deg"] = value
    elif name == "step_m":
        if terrain.get("kind") != "steps":
            raise SpecError(
                source, where, "step_m needs a base scenario whose terrain is steps (its at_x)"
            )
        terrain["height"] = value
    elif name == "speed":
        _set_speed(doc, value, source, where)
    elif name in ("seed", "duration"):
        doc[name] = value
    else:
        section, _, key = name.partition(".")
        doc.setdefault(section, {})[key] = value


def _set_speed(doc: dict, speed, source: str, where: str) -> None:
    if isinstance(speed, bool) or not isinstance(speed, int | float) or not speed >= 0:
        raise SpecError(source, where, f"{speed!r} is not a speed (m/s, >= 0)")
    moving = [
        ev["velocity"]
        for ev in doc.get("timeline") or []
        if isinstance(ev, dict)
        and isinstance(ev.get("velocity"), dict)
        and math.hypot(ev["velocity"].get("vx", 0), ev["velocity"].get("vy", 0)) > 0
    ]
    if not moving:
        raise SpecError(source, where, "speed: the base scenario's timeline never moves")
    for v in moving:
        norm = math.hypot(v.get("vx", 0), v.get("vy", 0))
        for axis in ("vx", "vy"):
            if axis in v:
                v[axis] = round(v[axis] * speed / norm, 6)
