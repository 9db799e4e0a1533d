"""One sweep case: `ragno run --lockstep` on its scenario as a child process, its row of results.

The same function runs a case on this machine (a thread of the local pool) and inside a
Ray task on any node: it needs only the scenario's text. Each case is a whole stack of
its own (router on a free port, its own RAGNO_ROBOT name: ragno.experiment.runner), so
cases running at once never see each other's messages. A case that fails is a row with
its error; one that outlives its timeout is killed with its services and is a row too.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from ragno import REPO
from ragno.runtime.lifeline import tied_to_this_process

# A stack takes a few seconds to come up (more on a loaded machine) before `ragno run`'s
# own deadline starts: the child is killed this long after its --timeout.
STARTUP_GRACE_S = 45.0
STOP_GRACE_S = 5.0  # between SIGTERM and SIGKILL for a case past its time
LOG_TAIL_LINES = 15
OK, FAILED, TIMEOUT = "ok", "failed", "timeout"


class Running:
    """The child processes running now, so an interrupted sweep can end them all."""

    def __init__(self):
        self._procs: set[subprocess.Popen] = set()
        self._lock = threading.Lock()
        self.stopping = False

    def add(self, p: subprocess.Popen) -> None:
        with self._lock:
            self._procs.add(p)

    def discard(self, p: subprocess.Popen) -> None:
        with self._lock:
            self._procs.discard(p)

    def stop_all(self) -> None:
        self.stopping = True
        with self._lock:
            procs = list(self._procs)
        for p in procs:
            _end(p)


def ragno_command() -> list[str]:
    """The `ragno` of this interpreter's environment."""
    exe = Path(sys.executable).with_name("ragno")
    if exe.is_file():
        return [str(exe)]
    return [sys.executable, "-c", "import sys; from ragno.cli import main; sys.exit(main())"]


def run_case(
    text: str,
    case_id: str,
    timeout: float | None = None,
    workdir: str | None = None,
    running: Running | None = None,
) -> dict:
    """Run the scenario `text` in lockstep; a row: case, status, error, wall_s, host, metrics.

    `timeout` is `ragno run --timeout` (its wall-clock limit once the stack is up; None:
    its default). The scenario and the services' log go into `workdir` (a temporary
    directory, removed, when None).
    """
    with tempfile.TemporaryDirectory(prefix="ragno-sweep-") as tmp:
        wd = Path(workdir) if workdir else Path(tmp)
        (wd / "cases").mkdir(parents=True, exist_ok=True)
        (wd / "logs").mkdir(parents=True, exist_ok=True)
        scen, log = wd / "cases" / f"{case_id}.yaml", wd / "logs" / f"{case_id}.log"
        scen.write_text(text)
        cmd = [*ragno_command(), "run", str(scen), "--lockstep", "--json", "--log", str(log)]
        if timeout is not None:
            cmd += ["--timeout", f"{timeout:g}"]
        limit = (timeout if timeout is not None else _default_timeout(text)) + STARTUP_GRACE_S
        t0 = time.monotonic()
        code, out, err, killed = _supervise(cmd, limit, running)
        row = {"case": case_id, "wall_s": round(time.monotonic() - t0, 2), "host": os.uname()[1]}
        return {**row, **_outcome(code, out, err, killed, limit, log)}


def run_case_retrying(
    text: str, case_id: str, timeout=None, workdir=None, running=None, retries: int = 0
) -> dict:
    """`run_case`, again up to `retries` times while it fails: a stack that did not come
    up on an overloaded machine comes up the next time. A timeout is not tried again (it
    would cost the whole timeout again), nor anything once the sweep is stopping."""
    attempts = 0
    while True:
        attempts += 1
        row = run_case(text, case_id, timeout, workdir, running)
        stopping = running is not None and running.stopping
        if row["status"] != FAILED or stopping or attempts > retries:
            return {**row, "attempts": attempts}


def _default_timeout(text: str) -> float:
    from ragno.experiment.runner import TIMEOUT_BASE_S, TIMEOUT_PER_SIM_S
    from ragno.scenario import parse_scenario

    return TIMEOUT_BASE_S + TIMEOUT_PER_SIM_S * parse_scenario(text).duration


def _supervise(cmd: list[str], limit: float, running: Running | None):
    """Run `cmd` in its own process group; (exit code, stdout, stderr, killed for time)."""
    if running is not None and running.stopping:
        return None, "", "the sweep was interrupted", False
    # SIGTERM when the sweep dies, however it died: `ragno run` then stops its stack
    proc = subprocess.Popen(
        tied_to_this_process(cmd, signal.SIGTERM),
        cwd=REPO,  # ragno run finds compose.yaml from here
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    if running is not None:
        running.add(proc)
    try:
        out, err = proc.communicate(timeout=limit)
        return proc.returncode, out, err, False
    except subprocess.TimeoutExpired:
        _end(proc)
        out, err = proc.communicate()
        return proc.returncode, out, err, True
    finally:
        if running is not None:
            running.discard(proc)
        if proc.poll() is None:
            _end(proc)


def _end(proc: subprocess.Popen) -> None:
    """SIGTERM to the case's process group (the runner stops its services), then SIGKILL."""
    for sig, wait in ((signal.SIGTERM, STOP_GRACE_S), (signal.SIGKILL, STOP_GRACE_S)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def _outcome(code, out: str, err: str, killed: bool, limit: float, log: Path) -> dict:
    if killed:
        return {"status": TIMEOUT, "error": f"killed after {limit:.0f} s", "metrics": None}
    if code == 0:
        try:
            return {
                "status": OK,
                "error": None,
                "metrics": json.loads(out.strip().splitlines()[-1]),
            }
        except (ValueError, IndexError):
            return {
                "status": FAILED,
                "error": f"no metrics in the output: {out[-300:]!r}",
                "metrics": None,
            }
    lines = [ln for ln in (err or "").splitlines() if ln.strip()]
    first = next((ln for ln in lines if ln.startswith("ragno run:")), lines[0] if lines else "")
    status = TIMEOUT if "did not finish within" in first else FAILED
    tail = "\n".join(lines[-LOG_TAIL_LINES:])
    return {"status": status, "error": f"exit {code}: {first}", "log_tail": tail, "metrics": None}
