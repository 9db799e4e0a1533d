"""Run compose.yaml as local processes (profiles, depends_on, health, restart, stop).

Command line (`ragno/cli/up.py`):

    ragno up [-f compose.yaml] [-p PROFILE ...] [-s a,b | SERVICE ...] [--no-deps]
             [--dry-run] [-t GRACE] [--abort-on-failure] [--no-color]

Python API (what `ragno run SCENARIO` uses to bring up the services an experiment needs):

    from ragno.launch.launcher import Stack, StackError

    with Stack("compose.yaml", services=["sim", "gait"],        # plus their dependencies
               env={"RAGNO_ROBOT": "exp42"},                     # interpolation + processes
               overrides={"sim": {"command": ["ragno", "sim", "--lockstep"]}},
               out=log_file) as stack:                           # returns once ready
        ...                                                      # run the experiment
    # leaving the block stops every process (reverse dependency order)

- `Stack(file, profiles=, services=, no_deps=, env=, overrides=, out=, color=, grace=,
  backoff=, abort_on_failure=)`; `out` is a text stream (default stdout) or a callable
  `(service, line)`; launcher events come as service "up". `overrides` maps a service to
  keys applied like `x-ragno-local` (command, entrypoint, environment, healthcheck).
- `start(wait=True, timeout=120)` starts and, with `wait`, returns when every service runs
  and those with a health check are healthy; raises `StackError` (after stopping
  everything) when a service fails, a dependency never becomes healthy, or on timeout.
- `wait(timeout=None)` blocks until every service has ended, a fatal failure, or
  `request_stop()`; `stop(timeout=None) -> int` stops all (SIGTERM to each process
  group, SIGKILL after the grace period) and returns the exit code: 0, or the code of
  the first service that failed without a restart.
- `status()`, `pid(name)`, `tail(name)`, `plan`, `exit_code`.

Each service runs in its own session (process group), so stopping kills its children
too; on Linux it also dies with the launcher (PR_SET_PDEATHSIG) if the launcher is killed.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
import weakref
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import IO, Any

from ragno.launch import compose
from ragno.launch.compose import ComposeError, Plan, Service
from ragno.launch.procs import exit_text, session_members
from ragno.runtime.lifeline import tied_to_this_process

DEFAULT_GRACE = 3.0  # seconds between SIGTERM and SIGKILL, unless stop_grace_period
BACKOFF = (0.5, 30.0)  # restart delay: first, doubling up to max; reset after STABLE_S up
STABLE_S = 10.0  # a service up this long before it exited was not failing quickly
LEVEL_GRACE_MIN = 0.5  # s every dependency level gets to stop, even past the whole grace
STOP_POLL_S = 0.02  # while waiting for a process to exit
THREAD_JOIN_S = 2.0  # for a service's threads once its processes are gone
OUTPUT_JOIN_S = 1.0  # for a service's output readers after it exited
_COLORS = ("36", "33", "32", "35", "34", "31", "96", "93", "92", "95", "94", "91")
_live_stacks: weakref.WeakSet[Stack] = weakref.WeakSet()


class StackError(RuntimeError):
    """The stack could not be brought up; the message says which service and why."""


class _Unit:
    """One service's run-time state (guarded by the stack's condition variable)."""

    def __init__(self, svc: Service, color: str):
        self.svc, self.color = svc, color
        self.proc: subprocess.Popen | None = None
        self.checks: set[subprocess.Popen] = set()  # health probes running now
        self.state = "created"  # created waiting running restarting exited failed stopped
        self.started = self.healthy = self.unhealthy = self.done = self.failed = False
        self.exit_code: int | None = None
        self.restarts = 0
        self.tail: deque[str] = deque(maxlen=50)
        self.threads: list[threading.Thread] = []


def find_compose_file(start: Path | None = None) -> Path:
    """compose.yaml (or compose.yml, docker-compose.y*ml) here or in a parent directory."""
    here = (start or Path.cwd()).resolve()
    for d in (here, *here.parents):
        for name in ("compose.yaml", "compose.yml", "docker-compose.yaml", "docker-compose.yml"):
            if (d / name).is_file():
                return d / name
    raise ComposeError(f"no compose.yaml in {here} or its parents (give one with --file)")


class Stack:
    """A compose plan running as local processes. See the module docstring."""

    def __init__(
        self,
        file: str | os.PathLike | None = None,
        *,
        profiles: Iterable[str] = (),
        services: Iterable[str] | None = None,
        no_deps: bool = False,
        env: Mapping[str, str] | None = None,
        overrides: Mapping[str, Mapping[str, Any]] | None = None,
        out: IO[str] | Callable[[str, str], None] | None = None,
        color: bool | None = None,
        grace: float | None = None,
        backoff: tuple[float, float] = BACKOFF,
        abort_on_failure: bool = False,
        plan: Plan | None = None,
    ):
        self._env = dict(env or {})
        if plan is None:
            path = Path(file) if file else find_compose_file()
            project = compose.load(path, self._env, overrides)
            plan = project.select(list(profiles), list(services or []), no_deps)
            self.warnings = project.warnings
        else:
            self.warnings = []
        self.plan = plan
        self._out = sys.stdout if out is None else out
        if color is None:
            color = (
                not callable(self._out)
                and hasattr(self._out, "isatty")
                and self._out.isatty()
                and "NO_COLOR" not in os.environ
            )
        self._color = color
        self._grace_s, self._backoff, self._abort = grace, backoff, abort_on_failure
        self._cond = threading.Condition()
        self._write_lock = threading.Lock()
        self._units = {
            n: _Unit(s, _COLORS[i % len(_COLORS)]) for i, (n, s) in enumerate(plan.services.items())
        }
        self._width = max(len(n) for n in [*self._units, "up"])
        self._stop_evt = threading.Event()
        self._stopping = self._stopped = self._started = False
        self._stop_requested: str | None = None
        self._hurry = False
        self._fatal: str | None = None
        self._exit_code = 0
        self._announced_ready = False

    # -- public API ---------------------------------------------------------------------------
    def start(self, wait: bool = True, timeout: float = 120.0) -> Stack:
        if self._started:
            raise RuntimeError("Stack.start() called twice")
        self._started = True
        _live_stacks.add(self)
        for w in self.warnings:
            self._event(f"warning: {w}")
        self._event(
            f"starting {', '.join(self._units)}"
            + (f" (profiles: {', '.join(self.plan.profiles)})" if self.plan.profiles else "")
        )
        for u in self._units.values():
            self._thread(u, self._supervise, u)
        if wait:
            try:
                self.wait_ready(timeout)
            except BaseException:
                self.stop()
                raise
        return self

    def wait_ready(self, timeout: float = 120.0) -> None:
        """Block until every service runs (and is healthy if it has a check); StackError if not."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                if self._fatal:
                    raise StackError(self._fatal)
                for u in self._units.values():
                    if u.failed:
                        raise StackError(self._failure_text(u))
                if self._is_ready():
                    return
                if self._stopping:
                    raise StackError("the stack was stopped before it was ready")
                left = deadline - time.monotonic()
                if left <= 0:
                    summary = ", ".join(f"{n}: {s}" for n, s in self._status().items())
                    looping = [u for u in self._units.values() if u.restarts]
                    detail = "".join(
                        f"\n{u.svc.name} restarted {u.restarts} times; last output:\n"
                        + "\n".join(f"  {x}" for x in list(u.tail)[-5:])
                        for u in looping
                    )
                    raise StackError(f"stack not ready after {timeout:g} s ({summary}){detail}")
                self._cond.wait(min(left, 0.1))

    def wait(self, timeout: float | None = None) -> int | None:
        """Block until all services ended, a fatal failure, or request_stop(); the exit code
        so far, or None on timeout."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            with self._cond:
                if (
                    self._fatal
                    or self._stop_requested
                    or self._stopping
                    or all(u.done for u in self._units.values())
                ):
                    return self.exit_code
                if deadline is not None and time.monotonic() >= deadline:
                    return None
                announce = not self._announced_ready and self._is_ready()
                self._announced_ready |= announce
                if not announce:
                    self._cond.wait(0.1)  # short: signal handlers only set flags
            if announce:
                self._event("all services are up")

    def request_stop(self, reason: str = "stop requested") -> None:
        """Ask wait() to return; safe from a signal handler (sets a flag only)."""
        if self._stopping or self._stop_requested:
            self._hurry = True  # a second Ctrl-C: no more grace
        self._stop_requested = reason

    def stop(self, timeout: float | None = None) -> int:
        """Stop every service (reverse dependency order) and return the exit code."""
        with self._cond:
            if self._stopped or self._stopping:
                return self.exit_code
            self._stopping = True
            self._cond.notify_all()
        self._stop_evt.set()
        if self._stop_requested:
            self._event(f"{self._stop_requested}: stopping")
        t0 = time.monotonic()
        for level in reversed(self.plan.levels()):
            self._stop_level(level, t0, timeout)
        self._kill_leftovers()
        for u in self._units.values():
            for t in u.threads:
                t.join(timeout=THREAD_JOIN_S)
        with self._cond:
            self._stopped = True
            self._cond.notify_all()
        _live_stacks.discard(self)
        self._event(f"stopped (exit code {self.exit_code})")
        return self.exit_code

    def _grace(self, u: _Unit, timeout: float | None) -> float:
        """Seconds `u` gets between its stop signal and SIGKILL."""
        if timeout is not None:
            return timeout
        if self._grace_s is not None:
            return self._grace_s
        return u.svc.stop_grace_period if u.svc.stop_grace_period is not None else DEFAULT_GRACE

    def _stop_level(self, level, t0: float, timeout: float | None) -> None:
        """Signal every live service of one dependency level, then SIGKILL what outlives its
        grace (counted from the start of the stop, t0)."""
        live = [self._units[n] for n in level if self._alive(self._units[n])]
        for u in live:
            self._kill(u, u.svc.stop_signal)
        level_t = time.monotonic()
        for u in live:
            grace = self._grace(u, timeout)
            # Every level gets a moment even when an earlier one used the whole grace.
            until = max(t0 + grace, level_t + LEVEL_GRACE_MIN)
            while self._alive(u) and time.monotonic() < until and not self._hurry:
                time.sleep(STOP_POLL_S)
            if self._alive(u):
                self._event(
                    f"{u.svc.name}: killing it (second signal)"
                    if self._hurry
                    else f"{u.svc.name} did not stop in {grace:g} s: killing it"
                )
                self._kill(u, signal.SIGKILL)

    def _kill_leftovers(self) -> None:
        """SIGKILL what is left: running health checks, children of exited leaders."""
        for u in self._units.values():
            self._kill(u, signal.SIGKILL, session_only=True)
            with self._cond:
                checks = list(u.checks)
            for check in checks:
                self._kill_pid(check.pid, signal.SIGKILL)

    def __enter__(self) -> Stack:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def exit_code(self) -> int:
        return self._exit_code

    def status(self) -> dict[str, str]:
        with self._cond:
            return self._status()

    def pid(self, name: str) -> int | None:
        u = self._units[name]
        return u.proc.pid if u.proc is not None and u.proc.poll() is None else None

    def tail(self, name: str) -> list[str]:
        """The last lines the service printed."""
        return list(self._units[name].tail)

    # -- supervision --------------------------------------------------------------------------
    def _supervise(self, u: _Unit) -> None:
        try:
            if not self._wait_dependencies(u):
                return
            quick_failures = 0
            while True:
                t_start = time.monotonic()
                code = self._run_once(u)
                if code is None:
                    return
                again = u.svc.restart.should_restart(code, u.restarts)
                self._event(
                    f"{u.svc.name} {exit_text(code)}"
                    + (
                        ""
                        if again or code == 0 or u.svc.restart.policy == "no"
                        else f"; gave up after {u.restarts} restarts ({u.svc.restart})"
                    )
                )
                if not again:
                    self._finish(u, code)
                    return
                up_s = time.monotonic() - t_start
                quick_failures = 0 if up_s >= STABLE_S else quick_failures + 1
                if self._stop_evt.wait(self._restart_delay(u, quick_failures)):
                    return
        except Exception as exc:  # noqa: BLE001 - a launcher bug must still end the stack cleanly
            self._event(f"{u.svc.name}: launcher error: {exc!r}")
            self._finish(u, 1, fatal=f"launcher error in {u.svc.name}: {exc!r}")
        finally:
            with self._cond:
                u.done = True
                self._cond.notify_all()

    def _run_once(self, u: _Unit) -> int | None:
        """Start the service and wait for it to exit: its exit code (127: could not start),
        or None when the stack is stopping."""
        started = self._spawn(u)
        if started is None:
            return None
        code = u.proc.wait() if started else 127
        self._kill(u, signal.SIGKILL, session_only=True)  # as Docker ends a container
        for t in u.threads:
            if t.name.endswith("-out"):
                t.join(timeout=OUTPUT_JOIN_S)
        with self._cond:
            u.healthy = False
            u.state = "exited"
            self._cond.notify_all()
            if self._stopping:
                u.state = "stopped"
                return None
        return code

    def _restart_delay(self, u: _Unit, quick_failures: int) -> float:
        """Count the restart and announce it; the backoff before it, s."""
        delay = min(self._backoff[0] * 2 ** max(quick_failures - 1, 0), self._backoff[1])
        u.restarts += 1
        limit = f"/{u.svc.restart.max_retries}" if u.svc.restart.max_retries else ""
        self._event(
            f"{u.svc.name} restarting in {delay:.1f} s "
            f"(restart {u.restarts}{limit}, {u.svc.restart})"
        )
        with self._cond:
            u.state = "restarting"
        return delay

    def _finish(self, u: _Unit, code: int, fatal: str | None = None) -> None:
        with self._cond:
            u.done, u.exit_code = True, code
            u.state = "exited" if code == 0 else "failed"
            if code != 0:
                u.failed = True
                if self._exit_code == 0:
                    self._exit_code = code if code > 0 else 128 - code
                if fatal or self._abort:
                    self._fatal = self._fatal or fatal or self._failure_text(u)
            self._cond.notify_all()

    def _failure_text(self, u: _Unit) -> str:
        lines = "\n".join(f"  {line}" for line in list(u.tail)[-10:])
        why = exit_text(u.exit_code) if u.exit_code is not None else u.state
        return f"service {u.svc.name} {why}" + (f"; its last output:\n{lines}" if lines else "")

    def _wait_dependencies(self, u: _Unit) -> bool:
        with self._cond:
            u.state = "waiting"
        for name, dep in u.svc.depends_on.items():
            d = self._units[name]
            with self._cond:
                self._cond.wait_for(
                    lambda d=d, c=dep.condition: self._stopping or _dependency(c, d) is not None
                )
                if self._stopping:
                    return False
                if _dependency(dep.condition, d):
                    continue
                why = (
                    "is unhealthy"
                    if d.unhealthy
                    else exit_text(d.exit_code)
                    if d.exit_code is not None
                    else "did not start"
                )
            self._event(f"{u.svc.name} not started: dependency {name} {why}")
            with self._cond:
                u.state, u.done = "failed", True
                self._exit_code = self._exit_code or 1
                self._fatal = self._fatal or (
                    f"service {u.svc.name} not started: its dependency "
                    f"{name} {why}\n{self._failure_text(d)}"
                )
                self._cond.notify_all()
            return False
        return True

    def _process_env(self, svc: Service) -> dict[str, str]:
        env = {**os.environ, **self._env}
        # The venv's bin first: `ragno`/`python` inside shells and child processes too.
        env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
        env.setdefault("PYTHONUNBUFFERED", "1")  # line-by-line output through the pipe
        env.update(svc.environment)
        return env

    def _popen(self, argv: list[str], svc: Service, **kw: Any) -> subprocess.Popen:
        # dies with the launcher even if it is SIGKILLed
        return subprocess.Popen(
            tied_to_this_process(argv),
            cwd=svc.working_dir,
            env=self._process_env(svc),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            **kw,
        )

    def _spawn(self, u: _Unit) -> bool | None:
        """True: running; False: could not be started (counts as exit 127); None: stopping."""
        error = None
        with self._cond:  # under the lock: stop() never misses a process started late
            if self._stopping:
                return None
            try:
                u.proc = self._popen(u.svc.argv, u.svc)
                u.started, u.healthy, u.unhealthy, u.state = True, False, False, "running"
            except OSError as exc:  # e.g. its working_dir is gone
                u.proc, error = None, exc
            u.threads = [t for t in u.threads if t.is_alive()]
            self._cond.notify_all()
        if u.proc is None:
            self._event(f"{u.svc.name} cannot start: {error}")
            return False
        self._event(f"{u.svc.name} started (pid {u.proc.pid})")
        if u.proc.stdout is not None:
            self._thread(u, self._pump, u, u.proc.stdout, suffix="-out")
        if u.svc.healthcheck is not None:
            self._thread(u, self._monitor, u, u.proc, suffix="-health")
        return True

    def _thread(self, u: _Unit, fn: Callable, *args: Any, suffix: str = "") -> None:
        t = threading.Thread(target=fn, args=args, daemon=True, name=f"up-{u.svc.name}{suffix}")
        u.threads.append(t)
        t.start()

    def _pump(self, u: _Unit, stream: IO[bytes]) -> None:
        with stream:
            for raw in iter(stream.readline, b""):
                line = raw.decode("utf-8", "replace").rstrip("\r\n")
                u.tail.append(line)
                self._write(u.svc.name, line, u.color)

    def _monitor(self, u: _Unit, proc: subprocess.Popen) -> None:
        """Docker's health semantics: a probe every interval (start_interval during
        start_period, whose failures do not count until a first success); `retries`
        failures in a row make it unhealthy."""
        hc = u.svc.healthcheck
        assert hc is not None
        t0, failures, seen_healthy = time.monotonic(), 0, False
        while True:
            booting = not seen_healthy and time.monotonic() - t0 < hc.start_period
            if self._stop_evt.wait(hc.start_interval if booting else hc.interval):
                return
            if proc.poll() is not None:
                return
            ok, output = self._probe(u, hc)
            if self._stopping or proc.poll() is not None:
                return
            event = None
            with self._cond:
                if ok:
                    failures, seen_healthy = 0, True
                    if not u.healthy:
                        u.healthy, u.unhealthy = True, False
                        event = f"{u.svc.name} is healthy"
                elif seen_healthy or time.monotonic() - t0 >= hc.start_period:
                    failures += 1
                    if failures >= hc.retries and not u.unhealthy:
                        u.healthy, u.unhealthy = False, True
                        event = f"{u.svc.name} is unhealthy: {output or 'check failed'}"
                self._cond.notify_all()
            if event:
                self._event(event)

    def _probe(self, u: _Unit, hc: compose.Healthcheck) -> tuple[bool, str]:
        with self._cond:
            if self._stopping:
                return False, "stopping"
            try:
                check = self._popen(list(hc.argv), u.svc)
            except OSError as exc:
                return False, str(exc)
            u.checks.add(check)
        try:
            out, _ = check.communicate(timeout=hc.timeout)
            lines = out.decode("utf-8", "replace").strip().splitlines()
            return check.returncode == 0, (lines[-1] if lines else f"exit {check.returncode}")
        except subprocess.TimeoutExpired:
            self._kill_pid(check.pid, signal.SIGKILL)
            check.communicate()
            return False, f"check timed out after {hc.timeout:g} s"
        finally:
            with self._cond:
                u.checks.discard(check)

    # -- processes ----------------------------------------------------------------------------
    @staticmethod
    def _alive(u: _Unit) -> bool:
        return u.proc is not None and u.proc.poll() is None

    def _kill(self, u: _Unit, sig: int, session_only: bool = False) -> None:
        if u.proc is None:
            return
        if not session_only and self._alive(u):
            self._kill_pid(u.proc.pid, sig)
        else:
            for pid in session_members(u.proc.pid):
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, sig)

    @staticmethod
    def _kill_pid(pid: int, sig: int) -> None:
        """Signal a service's whole session: its process group, and members that moved to
        another group (shell job control)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(pid, sig)
        for member in session_members(pid):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(member, sig)

    # -- output -------------------------------------------------------------------------------
    def _event(self, text: str) -> None:
        self._write("up", text, "1")

    def _write(self, name: str, line: str, color: str) -> None:
        out = self._out
        with self._write_lock:
            try:
                if callable(out):
                    out(name, line)
                    return
                prefix = f"{name:<{self._width}} | "
                if self._color:
                    prefix = f"\033[{color}m{prefix}\033[0m"
                out.write(prefix + line + "\n")
                out.flush()
            except (ValueError, OSError):  # closed or broken output must not stop the stack
                pass

    def _is_ready(self) -> bool:
        return all(
            (u.done and u.exit_code == 0)
            or (u.state == "running" and (u.healthy or u.svc.healthcheck is None))
            for u in self._units.values()
        )

    def _status(self) -> dict[str, str]:
        out = {}
        for n, u in self._units.items():
            s = u.state
            if s == "running" and u.svc.healthcheck is not None:
                s += " (healthy)" if u.healthy else " (unhealthy)" if u.unhealthy else " (starting)"
            out[n] = s
        return out


def _dependency(condition: str, d: _Unit) -> bool | None:
    """Whether dependency `d` meets `condition`: True, False (never will), None (not yet)."""
    if condition == "service_healthy":
        return True if d.healthy else False if (d.unhealthy or d.done) else None
    if condition == "service_completed_successfully":
        return (d.exit_code == 0) if d.done else None
    return True if d.started else False if d.done else None


@atexit.register
def stop_live_stacks() -> None:
    """Stop every stack this process started that is still up (at exit, on SIGTERM)."""
    for stack in list(_live_stacks):
        stack.stop(timeout=1.0)
