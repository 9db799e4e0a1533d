"""The control path's CPU priority: the class's nice value, its refusal said, the real stack."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from local_stack import walking_stack

from ragno.config import ConfigError
from ragno.runtime import priority


def _may_raise_priority() -> bool:
    """Whether this host lets a process of ours into the real-time class and to a lower
    nice value (root or CAP_SYS_NICE, and a kernel whose cgroup allows it), tried in a
    child process."""
    probe = (
        "import os; os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(1)); "
        "os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0)); "
        "os.setpriority(os.PRIO_PROCESS, 0, -1)"
    )
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


RAISE = _may_raise_priority()
NO_RAISE = "this host refuses SCHED_RR or a lower nice value to our processes"


def _threads(pid: int) -> dict[str, set[tuple[int, int, int]]]:
    """Each thread name of a process and the (policy, rt priority, nice) its threads run at."""
    out: dict[str, set[tuple[int, int, int]]] = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            comm = Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip()
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue  # a thread that ended meanwhile
        f = stat.rsplit(")", 1)[1].split()  # f[i] is field i + 3 of proc(5)
        out.setdefault(comm, set()).add((int(f[38]), int(f[37]), int(f[16])))
    return out


def _all(threads: dict) -> set:
    return set().union(*threads.values())


RR = os.SCHED_RR


def _children(pid: int) -> list[int]:
    kids = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            kids += [int(c) for c in Path(f"/proc/{pid}/task/{tid}/children").read_text().split()]
        except OSError:
            pass
    return kids


def test_the_mode_from_the_environment():
    assert priority.mode({}) == "auto"
    assert priority.mode({"RAGNO_PRIORITY": " Nice "}) == "nice"
    with pytest.raises(ConfigError, match="RAGNO_PRIORITY='fast': one of auto, nice, off"):
        priority.mode({"RAGNO_PRIORITY": "fast"})
    with pytest.raises(ValueError, match="unknown priority class"):
        priority.apply("x", "urgent", env={})
    assert priority.apply("vision", priority.NORMAL, env={}).policy == "unchanged"
    assert priority.apply("gait", priority.CONTROL, env={"RAGNO_PRIORITY": "off"}).policy == (
        "unchanged"
    )


def test_only_a_paced_real_time_service_has_a_deadline():
    from ragno.services.sim.settings import SimSettings

    from ragno.gait import GaitSettings

    assert priority.has_deadline(SimSettings()) and priority.has_deadline(GaitSettings())
    assert not priority.has_deadline(SimSettings(lockstep=True))
    assert not priority.has_deadline(GaitSettings(lockstep=True))
    assert not priority.has_deadline(SimSettings(realtime_factor=0.0))  # unpaced
    assert priority.has_deadline(SimSettings(realtime_factor=0.5))


def test_a_refused_raise_falls_back_and_is_said(monkeypatch, caplog):
    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(priority.os, "sched_setscheduler", lambda *a: None)
    monkeypatch.setattr(priority, "_realtime", refuse)
    monkeypatch.setattr(priority.os, "setpriority", refuse)
    out = priority.apply("gait", priority.CONTROL, env={})
    assert out.policy == "unchanged"
    assert "SCHED_RR 10" in out.refused and "nice -10" in out.refused
    assert "gait" in out.refused and "CAP_SYS_NICE" in out.refused
    assert any("cannot raise its CPU priority" in r.getMessage() for r in caplog.records)


def test_an_ordinary_thread_leaves_the_process_where_it_was():
    before = (os.sched_getscheduler(0), os.getpriority(os.PRIO_PROCESS, 0))
    seen = {}

    def body():
        os.setpriority(os.PRIO_PROCESS, 0, 7)  # raising a nice value needs no privilege
        priority.ordinary_thread()
        seen["thread"] = (os.sched_getscheduler(0), os.getpriority(os.PRIO_PROCESS, 0))

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen["thread"] == (os.SCHED_OTHER, 7)  # never raised
    assert (os.sched_getscheduler(0), os.getpriority(os.PRIO_PROCESS, 0)) == before


PROBE = (
    "import os; from ragno.runtime import priority as p; "
    "o = p.apply('gait', p.CONTROL, lockstep=LOCKSTEP); "
    "print(o.policy, os.sched_getscheduler(0), os.getpriority(os.PRIO_PROCESS, 0), "
    "bool(o.refused))"
)


def _probe(lockstep: bool = False, env: dict | None = None, user: list | None = None) -> str:
    code = PROBE.replace("LOCKSTEP", str(lockstep))
    run = subprocess.run(
        [*(user or []), sys.executable, "-c", code],
        env={**os.environ, **(env or {})},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    return run.stdout.strip() + "\n" + run.stderr


@pytest.mark.skipif(not RAISE, reason=NO_RAISE)
def test_real_time_lockstep_and_the_modes_in_a_process():
    rr, other = os.SCHED_RR, os.SCHED_OTHER
    assert _probe().startswith(f"rr 10 {rr} 0 False")
    assert _probe(lockstep=True).startswith(f"unchanged {other} 0 False")
    assert _probe(env={"RAGNO_PRIORITY": "nice"}).startswith(f"nice -10 {other} -10 False")
    assert _probe(env={"RAGNO_PRIORITY": "off"}).startswith(f"unchanged {other} 0 False")


@pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("setpriv") is None,
    reason="runs the probe as user nobody without capabilities: needs root and setpriv",
)
def test_an_unprivileged_service_says_what_it_cannot():
    nobody = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
    nobody += ["--inh-caps=-all", "--bounding-set=-all"]
    out = _probe(user=nobody)
    assert out.startswith(f"unchanged {os.SCHED_OTHER} 0 True"), out
    assert "gait: cannot raise its CPU priority to the real-time class SCHED_RR 10" in out
    assert "ulimit -r" in out


@pytest.mark.skipif(not RAISE, reason=NO_RAISE)
def test_the_stack_runs_its_control_path_first(tmp_path, robot_name):
    """On the real stack in real time every thread of the sim (its physics process too)
    runs in the real-time class at the robot's priority, the gait, the reflex and the
    router between them just below; the camera's thread (and its renderer's) and the
    planner in the ordinary class."""
    env = {"RAGNO_SIM_CAMERA": "true"}
    services = ["sim", "gait", "reflex", "planner"]
    with walking_stack(tmp_path, robot_name, services, **env) as (stack, _w, _s):
        for name in ("router", "gait", "reflex"):
            got = _all(_threads(stack.pid(name)))
            assert got == {(RR, priority.CONTROL_RT, 0)}, (name, got)
        assert _all(_threads(stack.pid("sim"))) == {(RR, priority.ROBOT_RT, 0)}
        physics = [p for p in _children(stack.pid("sim")) if "worker" in _cmdline(p)]
        assert len(physics) == 1
        threads = _threads(physics[0])
        assert (RR, priority.ROBOT_RT, 0) in _all(threads), threads  # the physics
        assert (os.SCHED_OTHER, 0, 0) in _all(threads), threads  # the camera
        for name, values in threads.items():
            if name.startswith("llvmpipe"):  # Mesa's renderer threads, started by the camera
                assert values == {(os.SCHED_OTHER, 0, 0)}, threads
        assert {p for p, _, _ in _all(_threads(stack.pid("planner")))} == {os.SCHED_OTHER}


def _cmdline(pid: int) -> str:
    return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()


@pytest.mark.parametrize("service", ["router", "reflex"])
def test_a_wrong_priority_mode_is_a_clear_error(service):
    run = subprocess.run(
        [str(Path(sys.executable).with_name("ragno")), service],
        env={**os.environ, "RAGNO_PRIORITY": "fast"},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2, run.stderr
    assert "RAGNO_PRIORITY='fast': one of auto, nice, off" in run.stderr
    assert "Traceback" not in run.stderr
