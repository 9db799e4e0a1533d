"""Process facts the launcher needs from the OS: a session's members, an exit's words."""

from __future__ import annotations

import contextlib
import os
import signal


def exit_text(code: int) -> str:
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"was killed by {signal.Signals(-code).name} (exit code {128 - code})"
    return f"exited with code {code}"


def session_members(sid: int) -> list[int]:
    """Processes in session `sid` other than its leader (Linux /proc; empty elsewhere)."""
    members = []
    try:
        entries = os.listdir("/proc")
    except OSError:
        return members
    for entry in entries:
        if not entry.isdigit() or int(entry) == sid:
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if len(fields) > 3 and int(fields[3]) == sid:  # state ppid pgrp session ...
            members.append(int(entry))
    return members
