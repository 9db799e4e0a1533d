"""`--profile hil` for the bring-up tools: the simulated hardware (`ragno hil --no-bridge`) as
a child process, its master's UART on a pty, so doctor and calibrate talk to real firmware.
"""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

START_TIMEOUT_S = 120.0  # a first run builds the harness and the firmware
POLL_S = 0.1
STOP_GRACE_S = 10.0
# Before a bring-up tool talks to it the firmware has booted and the robot has settled on
# its feet (sim seconds ~ wall seconds: the hil runs at about real time).
SETTLE_S = 1.0


class HilError(RuntimeError):
    """The simulated hardware did not come up; the message has its log's tail."""


class HilRobot:
    """`with HilRobot(extra) as pty:` the hil running, its pty's path."""

    def __init__(self, extra_args: str = "", robot: str | None = None):
        self.extra = shlex.split(extra_args)
        self.dir = Path(tempfile.mkdtemp(prefix="ragno-bringup-"))
        self.robot = robot or f"bringup{os.getpid()}"
        self.proc: subprocess.Popen | None = None
        self.log_path = self.dir / "hil.log"

    def _cmd(self) -> list[str]:
        exe = Path(sys.executable).with_name("ragno")
        cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "ragno.cli"]
        return cmd + [
            "hil",
            "--no-bridge",
            "--boot-wait-s",
            "0",
            "--run-dir",
            str(self.dir),
            "--robot",
            self.robot,
            *self.extra,
        ]

    def __enter__(self) -> str:
        log = open(self.log_path, "w")  # noqa: SIM115 - the child's, closed with it
        self.proc = subprocess.Popen(
            self._cmd(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        log.close()
        tty = self.dir / "tty"
        end = time.monotonic() + START_TIMEOUT_S
        while not tty.exists():
            if self.proc.poll() is not None or time.monotonic() > end:
                self.__exit__()
                raise HilError(f"ragno hil did not start: {self.log_path.read_text()[-2000:]}")
            time.sleep(POLL_S)
        time.sleep(SETTLE_S)
        return str(tty)

    def __exit__(self, *exc) -> None:
        p = self.proc
        if p is not None and p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
