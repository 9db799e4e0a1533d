"""Typed service configuration: defaults < YAML file < environment < flags, checked on read.

A service declares its configuration once as a dataclass of `param(...)` fields:

    @dataclass
    class GaitSettings(Settings):
        rate_hz: float = param(50.0, min=10, max=500, help="control rate")
        gait: str = param("tripod", choices=("tripod", "wave", "ripple"))

`add_config_args(parser, GaitSettings)` gives it `--config FILE` and one flag per field
(`--rate-hz 100`); `config_from_args(GaitSettings, "gait", args)` merges, in order, the
defaults, the file (its top level, or its `gait:` section), the environment
(`RAGNO_GAIT_RATE_HZ=100`) and the flags. Unknown keys, wrong types and values out of
range are `ConfigError`s that name the key and where it came from.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

S = TypeVar("S", bound="Settings")


class ConfigError(ValueError):
    """A bad configuration value; the message names the key and its source."""


def param(
    default: Any,
    *,
    min: float | None = None,
    max: float | None = None,  # noqa: A002
    choices: tuple | None = None,
    help: str = "",
) -> Any:  # noqa: A002
    """A configuration field with its range and help text."""
    meta = {"min": min, "max": max, "choices": choices, "help": help}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclasses.dataclass
class Settings:
    """Base of every service configuration."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def describe(self) -> str:
        """One line per field, for the start-up log."""
        return ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items())

    def updated(self: S, changes: dict[str, Any], source: str = "update") -> S:
        """A copy with `changes` applied and checked (for the parameter queryable)."""
        values = self.to_dict()
        fields = _fields(type(self))
        for key, raw in changes.items():
            if key not in fields:
                raise ConfigError(f"{source}: unknown key {key!r}; known: {', '.join(fields)}")
            values[key] = _coerce(fields[key], raw, f"{source}: {key}")
        return _build(type(self), values, source)


def _fields(cls: type) -> dict[str, dataclasses.Field]:
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        f.type = hints[f.name]
        out[f.name] = f
    return out


def _base_type(tp: Any) -> tuple[Any, bool]:
    """(inner type, optional?) for `X | None`."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return (args[0] if len(args) == 1 else str), True
    return tp, False


def _plain(convert: type, raw: Any, what: str) -> Any:
    """convert(raw), or a ValueError in plain words (not Python's own conversion text)."""
    if not isinstance(raw, (str, int, float)):
        raise ValueError(f"{raw!r} is not {what} (a {type(raw).__name__})")
    try:
        return convert(raw)
    except ValueError:
        raise ValueError(f"{raw!r} is not {what}") from None


def _coerce(f: dataclasses.Field, raw: Any, where: str) -> Any:
    tp, optional = _base_type(f.type)
    if raw is None or (isinstance(raw, str) and raw.lower() in ("none", "null") and optional):
        if optional:
            return None
        raise ConfigError(f"{where}: a value is required")
    origin = typing.get_origin(tp)
    try:
        if tp is bool:
            if isinstance(raw, bool):
                return raw
            s = str(raw).strip().lower()
            if s in ("1", "true", "yes", "on"):
                return True
            if s in ("0", "false", "no", "off"):
                return False
            raise ValueError(f"{raw!r} is not a boolean")
        if tp is int:
            if isinstance(raw, bool) or (isinstance(raw, float) and not raw.is_integer()):
                raise ValueError(f"{raw!r} is not an integer")
            return _plain(int, raw, "an integer")
        if tp is float:
            if isinstance(raw, bool):
                raise ValueError(f"{raw!r} is not a number")
            v = _plain(float, raw, "a number")
            if v != v or v in (float("inf"), float("-inf")):
                raise ValueError(f"{raw!r} is not a finite number")
            return v
        if tp is str:
            if not isinstance(raw, (str, int, float)) or isinstance(raw, bool):
                raise ValueError(f"{raw!r} is not a string")
            return str(raw)
        if origin in (list, tuple):
            (inner,) = typing.get_args(tp)[:1] or (str,)
            if not isinstance(raw, (str, list, tuple)):
                raise ValueError(f"{raw!r} is not a list")
            items = raw.split(",") if isinstance(raw, str) else list(raw)
            sub = dataclasses.field()
            sub.type = inner
            sub.metadata = {}
            vals = [_coerce(sub, x.strip() if isinstance(x, str) else x, where) for x in items]
            return origin(vals)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return raw


def _check_range(f: dataclasses.Field, value: Any, where: str) -> None:
    m = f.metadata
    if value is None:
        return
    if m.get("choices") and value not in m["choices"]:
        raise ConfigError(f"{where}: {value!r} is not one of {', '.join(map(str, m['choices']))}")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if m.get("min") is not None and value < m["min"]:
            raise ConfigError(f"{where}: {value} is below the minimum {m['min']}")
        if m.get("max") is not None and value > m["max"]:
            raise ConfigError(f"{where}: {value} is above the maximum {m['max']}")


def _build(
    cls: type[S], values: dict[str, Any], source: str, sources: dict[str, str] | None = None
) -> S:
    for name, f in _fields(cls).items():
        where = (sources or {}).get(name) or f"{source}: {name}"
        _check_range(f, values[name], where)
    return cls(**values)


def load_yaml_mapping(
    path: str | os.PathLike, what: str, error: type[Exception] = ConfigError
) -> dict:
    """A YAML file whose top level is a mapping; `error(...)` names the file otherwise."""
    p = Path(path)
    if not p.is_file():
        raise error(f"{what} {p} does not exist")
    try:
        doc = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise error(f"{what} {p}: not valid YAML ({exc})") from None
    if not isinstance(doc, dict):
        raise error(f"{what} {p}: expected a mapping at the top")
    return doc


def _env_name(service: str, key: str) -> str:
    return f"RAGNO_{service.upper()}_{key.upper()}"


def load_config(
    cls: type[S],
    service: str,
    *,
    file: str | os.PathLike | None = None,
    env: typing.Mapping[str, str] | None = None,
    flags: dict[str, Any] | None = None,
) -> S:
    """Merge defaults, file, environment and flags into a checked `cls` instance."""
    env = os.environ if env is None else env
    fields = _fields(cls)
    values = {
        n: (f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default)
        for n, f in fields.items()
    }
    sources: dict[str, str] = {}
    if file:
        path = Path(file)
        doc = load_yaml_mapping(path, "config file", ConfigError)
        if isinstance(doc.get(service), dict):
            doc = doc[service]
        for key, raw in doc.items():
            if key not in fields:
                raise ConfigError(
                    f"{path}: unknown key {key!r} for {service}; known: {', '.join(fields)}"
                )
            values[key] = _coerce(fields[key], raw, f"{path}: {key}")
            sources[key] = f"{path}: {key}"
    for key, f in fields.items():
        name = _env_name(service, key)
        if name in env:
            values[key] = _coerce(f, env[name], f"environment {name}")
            sources[key] = f"environment {name}"
    for key, raw in (flags or {}).items():
        if raw is None:
            continue
        if key not in fields:
            raise ConfigError(f"flag --{key.replace('_', '-')}: unknown for {service}")
        values[key] = _coerce(fields[key], raw, f"flag --{key.replace('_', '-')}")
        sources[key] = f"flag --{key.replace('_', '-')}"
    return _build(cls, values, f"{service} config", sources)


def add_config_args(parser: argparse.ArgumentParser, cls: type[Settings]) -> None:
    """`--config FILE` and one flag per field, each with its default, range and help."""
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="YAML file: the fields below at the top level or in a section named after the service",
    )
    group = parser.add_argument_group("configuration (also RAGNO_<SERVICE>_<KEY> in the env)")
    for name, f in _fields(cls).items():
        tp, _ = _base_type(f.type)
        m = f.metadata
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        bits = [m.get("help") or ""]
        if m.get("min") is not None or m.get("max") is not None:
            bits.append(f"range {m.get('min', '')}..{m.get('max', '')}")
        bits.append(f"default {default!r}")
        kwargs: dict[str, Any] = {
            "dest": f"cfg_{name}",
            "default": None,
            "help": "; ".join(b for b in bits if b),
        }
        if tp is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        else:
            kwargs["metavar"] = (
                "|".join(map(str, m["choices"])) if m.get("choices") else name.upper()
            )
        group.add_argument(f"--{name.replace('_', '-')}", **kwargs)


def config_from_args(cls: type[S], service: str, args: argparse.Namespace) -> S:
    flags = {k[4:]: v for k, v in vars(args).items() if k.startswith("cfg_")}
    return load_config(cls, service, file=getattr(args, "config", None), flags=flags)
