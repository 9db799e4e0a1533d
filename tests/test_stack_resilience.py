"""Losing a service mid-walk: kill -9 the gait; the robot holds, the gait restarts, walks on."""

from __future__ import annotations

import os
import signal
import time

from conftest import wait_until
from local_stack import subscribe, walking_stack

from ragno.msgs import Health, keys


def test_kill_gait_robot_holds_then_walks_again(tmp_path, robot_name):
    with walking_stack(tmp_path, robot_name, ["sim", "gait", "reflex"]) as (stack, w, s):
        health = keys.HEALTH.wildcard(robot_name)
        sub = subscribe(s, keys.HEALTH, health, lambda h: w.health.append((h.service, h.state)))
        sim_pid, reflex_pid = stack.pid("sim"), stack.pid("reflex")
        gait_pid = stack.pid("gait")
        os.kill(gait_pid, signal.SIGKILL)
        assert wait_until(lambda: w.watchdog_seen, 5), "the watchdog did not trip"
        # Holding: while the gait is gone the body neither walks on nor sinks.
        x_hold = w.x()
        time.sleep(0.4)
        with w.lock:
            held = [p for p in w.poses if p[0] > time.monotonic() - 0.4]
        assert held and max(abs(p[1] - x_hold) for p in held) < 0.02
        assert min(p[2] for p in held) > 0.04 and max(p[3] for p in held) < 10

        # The launcher restarts it by its policy, and the walk goes on.
        assert wait_until(lambda: stack.pid("gait") not in (None, gait_pid), 20), stack.tail("gait")
        x1 = w.x()
        assert wait_until(lambda: w.x() - x1 > 0.10, 40), stack.tail("gait")
        assert not w.watchdog
        # The others saw a health event, nothing more: same processes, still OK.
        assert (stack.pid("sim"), stack.pid("reflex")) == (sim_pid, reflex_pid)
        states = {svc: st for svc, st in w.health if svc in ("sim", "reflex")}
        assert all(st == Health.STATE_OK for st in states.values()), states
        sub.undeclare()
