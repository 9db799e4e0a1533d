"""The `ragno` command: help for every subcommand that exists, clear errors otherwise."""

from __future__ import annotations

import importlib
import subprocess

import pytest
from conftest import RAGNO

from ragno import cli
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
def test_subcommand_help(name, capsys):
    """In this process (the entry point itself runs above): each subcommand's parser builds
    and prints its help, which a separate interpreter per command only made slower."""
    with pytest.raises(SystemExit) as exit_:
        cli.main([name, "--help"])
    assert exit_.value.code == 0
    assert f"ragno {name}" in capsys.readouterr().out
