"""The `ragno` command: help for every subcommand that exists, clear errors otherwise."""

from __future__ import annotations

import importlib
import subprocess

import pytest
from conftest import RAGNO

from ragno.cli import COMMANDS


def test_top_level_help_lists_commands():
    r = subprocess.run([RAGNO, "--help"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0
    for name in COMMANDS:
        assert name in r.stdout


def test_unknown_command_is_a_clear_error():
    r = subprocess.run([RAGNO, "fly"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "unknown command 'fly'" in r.stderr


def _available():
    out = []
    for name, (mod, _) in COMMANDS.items():
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError:
            continue
        out.append(name)
    return out


@pytest.mark.parametrize("name", _available())
def test_subcommand_help(name):
    r = subprocess.run([RAGNO, name, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert f"ragno {name}" in r.stdout
