"""`ragno params --list` says when no service is alive instead of printing nothing (issue 16)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from conftest import wait_until

from ragno.cli.params import alive

RAGNO = str(Path(sys.executable).with_name("ragno"))


def params_list(robot: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [RAGNO, "params", "--list", "--timeout", "2"],
        env={**os.environ, "RAGNO_ROBOT": robot},
        capture_output=True,
        text=True,
        timeout=30,
    )


def test_list_says_none_is_alive(robot_name):
    r = params_list(robot_name)
    assert r.returncode == 1 and r.stdout == ""
    assert f"no service of robot {robot_name!r} is alive" in r.stderr


def test_list_names_the_alive(start_service, zsession, robot_name):
    svc = start_service("reflex")
    assert wait_until(lambda: "reflex" in alive(zsession, robot_name, 0.5), 15), svc.output()
    r = params_list(robot_name)
    assert r.returncode == 0 and r.stdout.split() == ["reflex"], r.stderr
