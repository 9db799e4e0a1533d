"""ragno.runtime.lifeline: a child started through it dies with its parent, however the
parent dies, and a command that cannot be run says so."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest
from conftest import wait_until

from ragno.runtime.lifeline import tied_to_this_process

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's"
)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_the_child_gets_its_signal_when_the_parent_is_killed(sig):
    parent = subprocess.Popen(
        [
            sys.executable,
            "-c",
            textwrap.dedent(
                f"""
                import subprocess, sys, time
                from ragno.runtime.lifeline import tied_to_this_process
                child = subprocess.Popen(tied_to_this_process(["sleep", "60"], {int(sig)}))
                print(child.pid, flush=True)
                time.sleep(60)
                """
            ),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    child = int(parent.stdout.readline())
    try:
        parent.kill()  # SIGKILL: no handler, no finally in the parent
        parent.wait(timeout=10)
        assert wait_until(lambda: not os.path.exists(f"/proc/{child}"), timeout=10)
    finally:
        if os.path.exists(f"/proc/{child}"):
            os.kill(child, signal.SIGKILL)


def test_a_command_that_cannot_run_names_itself():
    r = subprocess.run(
        tied_to_this_process(["/nonexistent/ragno-nothing", "x"]), capture_output=True, text=True
    )
    assert r.returncode == 127
    assert "cannot run /nonexistent/ragno-nothing" in r.stderr
