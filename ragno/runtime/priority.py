"""CPU priority of a service's process: the control loop ahead of perception and the viewers.

In real time the robot's period is 20 ms and the control path (the robot or its sim, the
gait, the reflex, the router between them) must answer within it. On a host that also
renders the camera, runs vision and viewers (or someone's build), a control process that
waits for a core answers late and the robot misses commands. So a control service asks the
kernel for a lower nice value (`CONTROL_NICE`) as it starts, before its session opens
threads (a thread inherits its creator's nice value; on Linux the value is per thread, so
the threads already running are set too). Everything else keeps the default, and a
thread that only makes the sim's sensors look real (the camera's renderer) runs below it.

A lower nice value needs root or CAP_SYS_NICE (in a container: `cap_add: [SYS_NICE]`,
compose.yaml) or an `RLIMIT_NICE` that allows it (`ulimit -e`); without them the service
says so once and runs at the priority it was started with. `RAGNO_NICE` (an integer) sets
the value for every service started with it; `RAGNO_NICE=off` leaves the priority alone.
Nothing here changes what a lockstep run computes, only who waits for a core.
"""

from __future__ import annotations

import logging
import os
import threading
from dataclasses import dataclass

from ragno.config import ConfigError

log = logging.getLogger("ragno.runtime")

ENV = "RAGNO_NICE"
CONTROL_NICE = -10  # CFS weight ~10x a default process: the control path gets its core first
NORMAL_NICE = 0
SENSOR_NICE = 5  # the sim's camera renderer: below vision, which consumes its frames
CONTROL, NORMAL = "control", "normal"
CLASSES = {CONTROL: CONTROL_NICE, NORMAL: NORMAL_NICE}


@dataclass(frozen=True)
class Outcome:
    """What `apply` did: the nice value asked for, the one the process has, and why not."""

    wanted: int | None  # None: left alone (RAGNO_NICE=off, or a normal service)
    nice: int
    refused: str | None = None


def wanted_nice(kind: str, env: dict | None = None) -> int | None:
    """The nice value a service of this class asks for (None: leave it)."""
    if kind not in CLASSES:
        raise ValueError(f"unknown priority class {kind!r}: one of {', '.join(CLASSES)}")
    raw = (os.environ if env is None else env).get(ENV, "").strip()
    if raw.lower() == "off":
        return None
    if raw:
        try:
            value = int(raw)
        except ValueError:
            raise ConfigError(f"{ENV}={raw!r}: an integer nice value (-20..19) or 'off'") from None
        if not -20 <= value <= 19:
            raise ConfigError(f"{ENV}={value}: a nice value is -20..19")
        return value if kind == CONTROL else None
    return CLASSES[kind] if kind == CONTROL else None


def current_nice() -> int:
    return os.getpriority(os.PRIO_PROCESS, 0)


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [threading.get_native_id()]


def set_thread_nice(value: int, tid: int | None = None) -> None:
    """One thread's nice value (Linux: `who` is a thread id; 0 the calling thread)."""
    os.setpriority(os.PRIO_PROCESS, 0 if tid is None else tid, value)


def apply(service: str, kind: str) -> Outcome:
    """Give this process (all its threads) the nice value of its class; say why not."""
    wanted = wanted_nice(kind)
    if wanted is None:
        return Outcome(None, current_nice())
    try:
        set_thread_nice(wanted)
        for tid in _threads():
            try:
                set_thread_nice(wanted, tid)
            except ProcessLookupError:
                pass  # a thread that ended meanwhile
    except PermissionError:
        now = current_nice()
        why = (
            f"{service}: cannot raise its CPU priority to nice {wanted} (stays at {now}): "
            f"not root and no CAP_SYS_NICE or RLIMIT_NICE; on a busy host its real-time "
            f"ticks may come late (grant CAP_SYS_NICE, `ulimit -e {20 - wanted}`, or set "
            f"{ENV}=off to silence this)"
        )
        log.warning(why)
        return Outcome(wanted, now, why)
    return Outcome(wanted, current_nice())


def lower_this_thread(nice: int = SENSOR_NICE) -> None:
    """Run the calling thread (and the threads it starts) at `nice` or below its present
    priority, whichever is lower; lowering a priority needs no privilege. Not with
    RAGNO_NICE=off."""
    if os.environ.get(ENV, "").strip().lower() == "off":
        return
    try:
        set_thread_nice(max(nice, current_nice()))
    except OSError as exc:  # not on Linux, or a sandbox without setpriority
        log.debug("could not lower the thread's priority: %s", exc)
