"""Typed configuration: merge order, ranges, unknown keys and types, each error names its source."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import pytest

from ragno.config import (
    ConfigError,
    Settings,
    add_config_args,
    config_from_args,
    load_config,
    param,
)


@dataclass
class Demo(Settings):
    rate_hz: float = param(50.0, min=10, max=500, help="control rate")
    gait: str = param("tripod", choices=("tripod", "wave"))
    leveling: bool = param(True)
    legs: list[int] = param([0, 1])
    device: str | None = param(None)


def test_defaults_file_env_flags_in_order(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("demo:\n  rate_hz: 60\n  gait: wave\n")
    cfg = load_config(
        Demo, "demo", file=f, env={"RAGNO_DEMO_RATE_HZ": "70"}, flags={"leveling": False}
    )
    assert (cfg.rate_hz, cfg.gait, cfg.leveling, cfg.legs) == (70.0, "wave", False, [0, 1])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            {"env": {"RAGNO_DEMO_RATE_HZ": "1000"}},
            "environment RAGNO_DEMO_RATE_HZ: 1000.0 is above",
        ),
        ({"env": {"RAGNO_DEMO_RATE_HZ": "fast"}}, "RAGNO_DEMO_RATE_HZ: 'fast' is not a number$"),
        ({"flags": {"gait": "gallop"}}, "flag --gait: 'gallop' is not one of tripod, wave"),
        ({"flags": {"leveling": "maybe"}}, "'maybe' is not a boolean"),
        ({"env": {"RAGNO_DEMO_RATE_HZ": "nan"}}, "not a finite number"),
    ],
)
def test_bad_values_name_their_source(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        load_config(Demo, "demo", **{"env": {}, **kwargs})


@pytest.mark.parametrize(
    "raw, words",
    [
        ("high", "'high' is not a number"),
        ([1], r"\[1\] is not a number \(a list\)"),
        ({"a": 1}, r"\{'a': 1\} is not a number \(a dict\)"),
    ],
)
def test_wrong_types_in_plain_words(raw, words):
    """A parameter of the wrong type says so in words, never Python's conversion text."""
    with pytest.raises(ConfigError, match=f"^params: rate_hz: {words}$") as err:
        Demo().updated({"rate_hz": raw}, source="params")
    assert "float()" not in str(err.value) and "convert" not in str(err.value)


def test_unknown_key_in_file(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("rate_hz: 60\nspeed: 3\n")
    with pytest.raises(ConfigError, match=r"unknown key 'speed'.*known: rate_hz"):
        load_config(Demo, "demo", file=f, env={})
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(Demo, "demo", file=tmp_path / "missing.yaml", env={})


def test_updated_validates_and_keeps_the_old_on_error():
    cfg = Demo()
    assert cfg.updated({"rate_hz": 100}).rate_hz == 100.0
    with pytest.raises(ConfigError, match="below the minimum"):
        cfg.updated({"rate_hz": 1})
    assert cfg.rate_hz == 50.0


def test_flags_from_argparse():
    p = argparse.ArgumentParser()
    add_config_args(p, Demo)
    args = p.parse_args(["--rate-hz", "80", "--no-leveling", "--legs", "3,4"])
    cfg = config_from_args(Demo, "demo", args)
    assert (cfg.rate_hz, cfg.leveling, cfg.legs) == (80.0, False, [3, 4])
    assert "range 10..500" in p.format_help()
