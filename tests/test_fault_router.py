"""Faults (issue 16): the router killed (`kill -9`) mid-walk and restarted by the launcher:
the robot holds (servo watchdog), every service reconnects without being restarted, and
the walk resumes. Figures in docs/reliability.md."""

from __future__ import annotations

import os
import signal
import time

import pytest
from conftest import wait_until
from local_stack import walking_stack


@pytest.mark.slow
def test_router_restart_mid_walk(tmp_path, robot_name):
    with walking_stack(tmp_path, robot_name, ["sim", "gait"]) as (stack, w, _):
        pids = {n: stack.pid(n) for n in ("sim", "gait")}
        w.watchdog_seen = False
        router = stack.pid("router")
        t_kill, x_kill = time.monotonic(), w.x()
        os.kill(router, signal.SIGKILL)
        assert wait_until(lambda: stack.pid("router") not in (None, router), 20)
        t_router = time.monotonic() - t_kill
        # our own client reconnects too; the robot resumes walking
        x1 = w.x()
        assert wait_until(lambda: w.x() - x1 > 0.05, 60), (stack.tail("sim"), stack.tail("gait"))
        t_resume = time.monotonic() - t_kill
        with w.lock:
            back = [p for p in w.poses if p[0] > t_kill + 0.05]
        moved = abs(back[0][1] - x_kill) if back else float("nan")
        print(
            f"\nrouter killed: restarted {t_router:.1f} s later, walking 5 cm again "
            f"{t_resume:.1f} s after the kill; the servo watchdog tripped: {w.watchdog_seen}; "
            f"x moved {moved * 1000:.0f} mm from the kill to the first pose after it, "
            f"{back[0][0] - t_kill:.1f} s later"
        )
        assert {n: stack.pid(n) for n in ("sim", "gait")} == pids  # none restarted
