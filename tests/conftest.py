"""Shared fixtures: an isolated Zenoh robot name per test, and service subprocess helpers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
# Offscreen rendering as the services use it (they set it before importing mujoco too).
os.environ.setdefault("MUJOCO_GL", "egl")
RAGNO = str(Path(sys.executable).with_name("ragno"))
# Build-time tools (the code generators) are scripts in tools/, imported by the drift tests.
sys.path.insert(0, str(REPO / "tools"))


@pytest.fixture
def robot_name() -> str:
    """A robot name no other test uses, so parallel Zenoh traffic never mixes."""
    return f"t{uuid.uuid4().hex[:10]}"


@pytest.fixture
def service_env(robot_name):
    env = dict(os.environ)
    env["RAGNO_ROBOT"] = robot_name
    env.setdefault("RAGNO_LOG", "INFO")
    return env


class Service:
    """A `ragno <name>` subprocess, stopped (SIGTERM, then SIGKILL) at teardown."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path):
        self.log_path = log
        self._log = open(log, "wb")
        self.proc = subprocess.Popen(
            [RAGNO, *args],
            env=env,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def terminate(self, timeout: float = 5.0) -> tuple[int, float]:
        """SIGTERM; returns (exit code, seconds it took)."""
        t0 = time.monotonic()
        self.proc.send_signal(signal.SIGTERM)
        rc = self.proc.wait(timeout=timeout)
        return rc, time.monotonic() - t0

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait(timeout=5)
        self._log.close()


@pytest.fixture
def start_service(service_env, tmp_path):
    started: list[Service] = []

    def start(*args: str, env: dict[str, str] | None = None) -> Service:
        svc = Service(
            list(args), {**service_env, **(env or {})}, tmp_path / f"{args[0]}-{len(started)}.log"
        )
        started.append(svc)
        return svc

    yield start
    for svc in started:
        svc.close()


@pytest.fixture
def zsession(robot_name):
    """A real Zenoh peer session for the test process, closed at teardown."""
    import zenoh

    s = zenoh.open(zenoh.Config())
    yield s
    s.close()


def wait_until(pred, timeout: float = 5.0, interval: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(interval)
    return pred()


def tagged_processes(tag: str) -> dict[int, str]:
    """pid -> command line of every process whose environment holds `tag` (a test sets it
    in the environment of a command it starts; every process that command starts inherits
    it), to find what a command left behind."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if tag.encode() in (entry / "environ").read_bytes():
                cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ")
                found[int(entry.name)] = cmd.decode(errors="replace")
        except OSError:
            continue
    return found


def terminate_when_up(
    argv: list[str], log: Path, service: str, count: int = 1, exit_s: float = 30.0
) -> None:
    """Start a ragno command (tagged), wait until `count` of its `service` processes run,
    SIGTERM it: it must exit with 128 + SIGTERM within `exit_s` and leave no process
    behind (anything left is killed)."""
    tag = uuid.uuid4().hex
    with open(log, "w") as err:
        proc = subprocess.Popen(
            argv,
            cwd=REPO,
            env=dict(os.environ, RAGNO_TEST_TAG=tag),
            stdout=subprocess.DEVNULL,
            stderr=err,
        )

    def running() -> int:
        return sum(f" {service} " in c for c in tagged_processes(tag).values())

    try:
        assert wait_until(lambda: running() >= count, 120, 0.5), log.read_text()[-3000:]
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=exit_s) == 128 + signal.SIGTERM
        assert wait_until(lambda: not tagged_processes(tag), 15, 0.2), tagged_processes(tag)
    finally:
        proc.kill()
        for pid in tagged_processes(tag):
            os.kill(pid, signal.SIGKILL)


def pytest_sessionstart(session):
    """The compiled caches first (below); in CI every tool the skip marks look for is
    installed by `make test`: a missing one is a set-up failure there, never a silent skip."""
    _compile_caches()
    if not os.environ.get("CI"):
        return
    import shutil

    tools = ("avr-gcc", "clang", "ip", "avrdude", "mount", "nft")
    missing = [t for t in tools if shutil.which(t) is None]
    if not Path("/usr/include/simavr/sim_avr.h").is_file():
        missing.append("libsimavr-dev")
    if not Path("/usr/bin/chromium").is_file():
        missing.append("chromium (the console's browser tests)")
    if os.geteuid() != 0:
        missing.append("root (network namespaces)")
    import importlib.util

    missing += [f"python {m}" for m in ("ray", "matplotlib") if not importlib.util.find_spec(m)]
    if missing:
        raise pytest.UsageError("CI is missing what make test installs: " + ", ".join(missing))


def _compile_caches() -> None:
    """The gait's kernels and the sim's substep loop compiled into their caches once, before
    any test, as a first `make demo` does on a fresh checkout: otherwise the first services
    a test starts compile them (minutes of CPU on a loaded host), and a real-time test
    measures the compiler, not the stack."""
    code = (
        "from ragno.robot import kernels; from ragno.twin import substeps\n"
        "kernels.cache_current() or kernels.first_call_s(); substeps.load()"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if done.returncode != 0:
        raise pytest.UsageError("compiling the kernels' caches failed:\n" + done.stderr[-3000:])


@pytest.fixture(scope="session")
def hil_walk(tmp_path_factory):
    """tests/hil_walk.py's walk on the hil profile (firmware in simavr driving the sim), with
    no injected fault: the reference the hil tests compare with, run once."""
    from hil_walk import run_walk

    return run_walk(tmp_path_factory.mktemp("hilwalk"), "hil")
