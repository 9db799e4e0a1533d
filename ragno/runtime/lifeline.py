"""A child process that dies with its parent: the command exec'd behind a PR_SET_PDEATHSIG guard."""

from __future__ import annotations

import os
import signal
import sys

# Exec'd in front of the command: the parent's death (even by SIGKILL) sends the child
# `sig` (PR_SET_PDEATHSIG survives exec; checking getppid closes the fork/prctl race).
_GUARD = (
    "import ctypes,os,sys\n"
    "ctypes.CDLL(None).prctl(1, int(sys.argv[2]))\n"
    "os.getppid() == int(sys.argv[1]) or sys.exit(137)\n"
    "try: os.execvp(sys.argv[3], sys.argv[3:])\n"
    "except OSError as e: sys.stderr.write(f'cannot run {sys.argv[3]}: {e}\\n'); "
    "sys.exit(127)\n"
)


def tied_to_this_process(argv: list[str], sig: int = signal.SIGKILL) -> list[str]:
    """`argv` to start so that the child gets `sig` when this process dies (Linux; elsewhere
    `argv` as it is). A thread-safe stand-in for Popen's preexec_fn."""
    if not sys.platform.startswith("linux"):
        return list(argv)
    return [sys.executable, "-c", _GUARD, str(os.getpid()), str(int(sig)), *argv]
