"""The control path's CPU priority: the class's nice value, its refusal said, the real stack."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest
from local_stack import walking_stack

from ragno.config import ConfigError
from ragno.runtime import priority


def _may_raise_priority() -> bool:
    """Root or CAP_SYS_NICE (bit 23 of the effective capabilities)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("CapEff:"):
            return bool(int(line.split()[1], 16) >> 23 & 1)
    return os.geteuid() == 0


def _thread_nices(pid: int) -> dict[str, set[int]]:
    """Each thread name of a process and the nice values its threads run at."""
    out: dict[str, set[int]] = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            comm = Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip()
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue  # a thread that ended meanwhile
        nice = int(stat.rsplit(")", 1)[1].split()[16])
        out.setdefault(comm, set()).add(nice)
    return out


def _children(pid: int) -> list[int]:
    kids = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            kids += [int(c) for c in Path(f"/proc/{pid}/task/{tid}/children").read_text().split()]
        except OSError:
            pass
    return kids


def test_the_classes_and_the_environment_override():
    assert priority.wanted_nice(priority.CONTROL, {}) == priority.CONTROL_NICE < 0
    assert priority.wanted_nice(priority.NORMAL, {}) is None
    assert priority.wanted_nice(priority.CONTROL, {"RAGNO_NICE": "-5"}) == -5
    assert priority.wanted_nice(priority.NORMAL, {"RAGNO_NICE": "-5"}) is None
    assert priority.wanted_nice(priority.CONTROL, {"RAGNO_NICE": "off"}) is None
    with pytest.raises(ConfigError, match="RAGNO_NICE='fast'"):
        priority.wanted_nice(priority.CONTROL, {"RAGNO_NICE": "fast"})
    with pytest.raises(ConfigError, match="-20..19"):
        priority.wanted_nice(priority.CONTROL, {"RAGNO_NICE": "-40"})
    with pytest.raises(ValueError, match="unknown priority class"):
        priority.wanted_nice("urgent", {})


def test_a_refused_raise_is_said_and_the_service_goes_on(monkeypatch, caplog):
    def refuse(which, who, value):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(priority.os, "setpriority", refuse)
    monkeypatch.delenv("RAGNO_NICE", raising=False)
    out = priority.apply("gait", priority.CONTROL)
    assert out.wanted == priority.CONTROL_NICE and out.nice == os.getpriority(os.PRIO_PROCESS, 0)
    assert out.refused and "CAP_SYS_NICE" in out.refused and "gait" in out.refused
    assert any("cannot raise its CPU priority" in r.getMessage() for r in caplog.records)


def test_a_lowered_thread_keeps_the_process_where_it_was():
    before = os.getpriority(os.PRIO_PROCESS, 0)
    seen = {}

    def body():
        priority.lower_this_thread(19)
        seen["thread"] = os.getpriority(os.PRIO_PROCESS, 0)

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen["thread"] == 19
    assert os.getpriority(os.PRIO_PROCESS, 0) == before


@pytest.mark.skipif(not _may_raise_priority(), reason="needs root or CAP_SYS_NICE to raise")
def test_the_stack_runs_its_control_path_first(tmp_path, robot_name):
    """On the real stack every thread of the sim (its physics process too), the gait, the
    reflex and the router between them runs at the control nice value; the camera's
    renderer below the default; the planner at the default."""
    env = {"RAGNO_SIM_CAMERA": "true"}
    with walking_stack(tmp_path, robot_name, ["sim", "gait", "reflex", "planner"], **env) as (
        stack,
        _w,
        _s,
    ):
        for name in ("router", "gait", "reflex", "sim"):
            nices = _thread_nices(stack.pid(name))
            assert set().union(*nices.values()) == {priority.CONTROL_NICE}, (name, nices)
        physics = [p for p in _children(stack.pid("sim")) if "worker" in _cmdline(p)]
        assert len(physics) == 1
        nices = _thread_nices(physics[0])
        assert priority.SENSOR_NICE in set().union(*nices.values()), nices  # the camera
        for name, values in nices.items():
            if name.startswith("llvmpipe"):  # Mesa's renderer threads, started by the camera's
                assert values == {priority.SENSOR_NICE}, nices
        assert priority.CONTROL_NICE in set().union(*nices.values()), nices  # the physics
        planner = _thread_nices(stack.pid("planner"))
        assert set().union(*planner.values()) == {os.getpriority(os.PRIO_PROCESS, 0)}, planner


def _cmdline(pid: int) -> str:
    return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
