"""CPU priority of a service's process: the control path ahead of perception and the viewers.

In real time the robot's period is 20 ms and the control path (the robot or its sim, the
gait, the reflex, the router between them) must answer within it. On a host that also
renders the camera, runs vision and viewers (or someone's build), a control process that
waits for a core answers late and the robot misses commands. So a control service asks
the kernel, as it starts and before its session opens threads, for

- real time: the round-robin real-time class (`SCHED_RR`), which runs before every
  ordinary process: the robot's side (`ROBOT`: the sim, the bridge; not hil, whose
  simulated AVR cores run flat out) at priority `ROBOT_RT`, the controllers (`CONTROL`:
  gait, reflex, the router) just below it, so a robot tick never waits for a controller;
- lockstep, or a sim unpaced (`--realtime-factor 0`): the priority it was started with.
  Nothing waits for a deadline there, and a process that runs flat out at a raised
  priority would take the host from everything else (a sweep's workers, the user's
  desktop).

A thread inherits its creator's policy and nice value, and on Linux both are per thread,
so the threads already running are set too. Everything else (vision, planner, recorder,
console) keeps the default, and so does the sim's camera thread (`ordinary_thread`): it is
a sensor, like vision that consumes its frames.

Raising a priority needs root or CAP_SYS_NICE, or the resource limits `RLIMIT_RTPRIO`
(`ulimit -r`, ≥ the priority) and `RLIMIT_NICE` (`ulimit -e`, 20 − the nice value) that
allow it — what compose.yaml gives the containers (`ulimits`), whose user is not root;
without them the service falls back to what it may (a nice value, else nothing) and says
so once. `RAGNO_PRIORITY`: `auto` (the default, as above), `nice` (never a real-time
class) or `off` (leave the priority alone). Nothing here changes what a lockstep run
computes, only who waits for a core. The kernel's real-time throttling (95 % of a core by
default, /proc/sys/kernel/sched_rt_runtime_us) still bounds a runaway real-time thread.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

from ragno.config import ConfigError

log = logging.getLogger("ragno.runtime")

ENV = "RAGNO_PRIORITY"
MODES = ("auto", "nice", "off")
ROBOT, CONTROL, NORMAL = "robot", "control", "normal"
ROBOT_RT = 20  # SCHED_RR priority of the robot's side (1..99)
CONTROL_RT = 10  # the controllers: below the robot they answer
CONTROL_NICE = -10  # CFS weight ~10x a default process


@dataclass(frozen=True)
class Outcome:
    """What `apply` did: the policy and nice value the process has, and what was refused."""

    policy: str  # "rr <prio>", "nice <n>", or "unchanged"
    refused: str | None = None


def mode(env: dict | None = None) -> str:
    raw = (os.environ if env is None else env).get(ENV, "auto").strip().lower() or "auto"
    if raw not in MODES:
        raise ConfigError(f"{ENV}={raw!r}: one of {', '.join(MODES)}")
    return raw


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def _every_thread(fn) -> None:
    """fn(tid) for this thread and then every thread of the process."""
    fn(0)
    for tid in _threads():
        try:
            fn(tid)
        except ProcessLookupError:
            pass  # a thread that ended meanwhile


def _realtime(prio: int) -> None:
    _every_thread(lambda tid: os.sched_setscheduler(tid, os.SCHED_RR, os.sched_param(prio)))


def _ordinary(nice: int | None) -> None:
    def one(tid: int) -> None:
        os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        if nice is not None:
            os.setpriority(os.PRIO_PROCESS, tid, nice)

    _every_thread(one)


def has_deadline(settings) -> bool:
    """Whether a service with these settings answers a clock in real time: not in lockstep,
    nor a sim unpaced (`realtime_factor` 0, as fast as it goes)."""
    if getattr(settings, "lockstep", False):
        return False
    return getattr(settings, "realtime_factor", 1.0) != 0


def apply(service: str, kind: str, lockstep: bool = False, env: dict | None = None) -> Outcome:
    """Give this process (all its threads) the priority of its class; say what was refused."""
    if kind not in (ROBOT, CONTROL, NORMAL):
        raise ValueError(f"unknown priority class {kind!r}: robot, control or normal")
    how = mode(env)
    if kind == NORMAL or how == "off" or lockstep:
        return Outcome("unchanged")
    refused = []
    if how == "auto":
        prio = ROBOT_RT if kind == ROBOT else CONTROL_RT
        try:
            _realtime(prio)
            return Outcome(f"rr {prio}")
        except (PermissionError, AttributeError) as exc:  # AttributeError: not Linux
            refused.append(f"the real-time class SCHED_RR {prio} ({exc.__class__.__name__})")
    try:
        _ordinary(CONTROL_NICE)
        out = Outcome(f"nice {CONTROL_NICE}")
    except PermissionError:
        refused.append(f"nice {CONTROL_NICE}")
        out = Outcome("unchanged")
    if refused:
        why = (
            f"{service}: cannot raise its CPU priority to {' or '.join(refused)}; runs at "
            f"{out.policy}: not root and no CAP_SYS_NICE, RLIMIT_RTPRIO or RLIMIT_NICE. On a "
            f"busy host its real-time ticks may come late (grant CAP_SYS_NICE or `ulimit -r "
            f"{ROBOT_RT}`, or set {ENV}=nice / off to silence this)"
        )
        log.warning(why)
        return Outcome(out.policy, why)
    return out


def relax(service: str) -> None:
    """A control service that finds itself in lockstep (a lockstep clock seen) leaves the
    real-time class for the ordinary one (its nice value as started)."""
    if mode() == "off":
        return
    try:
        if os.sched_getscheduler(0) == os.SCHED_OTHER:
            return
        _ordinary(None)
        log.info("%s: lockstep: the real-time class left for the ordinary one", service)
    except OSError as exc:
        log.warning("%s: could not leave the real-time class: %s", service, exc)


def ordinary_thread() -> None:
    """The calling thread (and the threads it starts) in the ordinary class at the default
    nice value, whatever its process runs at: lowering a priority needs no privilege."""
    if mode() == "off":
        return
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.setpriority(os.PRIO_PROCESS, 0, max(0, os.getpriority(os.PRIO_PROCESS, 0)))
    except (OSError, AttributeError) as exc:  # not on Linux, or a sandbox without it
        log.debug("could not lower the thread's priority: %s", exc)
