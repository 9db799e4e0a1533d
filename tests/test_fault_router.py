"""Faults (issue 16): the router killed (`kill -9`) mid-walk and restarted by the launcher:
the robot holds (servo watchdog), every service reconnects without being restarted, and
the walk resumes. Figures in docs/reliability.md."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest
from conftest import REPO, wait_until
from local_stack import Watch, free_port, router_client, stack_env

from ragno.launch.launcher import Stack
from ragno.msgs import VelocityCommand, keys
from ragno.runtime import codec


@pytest.mark.slow
def test_router_restart_mid_walk(tmp_path, robot_name):
    port = free_port()
    env = stack_env(robot_name, port)
    w = Watch()
    with (
        open(tmp_path / "stack.log", "w") as log,
        Stack(
            REPO / "compose.yaml",
            services=["sim", "gait"],
            env=env,
            out=log,
            backoff=(0.5, 2.0),
        ) as stack,
    ):
        s = router_client(port)
        stop = threading.Event()
        try:
            s.declare_subscriber(
                keys.TRUTH_POSE.expr(robot_name),
                lambda m: w.on_pose(codec.decode(keys.TRUTH_POSE, m.payload.to_bytes())),
            )
            s.declare_subscriber(
                keys.STATE_JOINTS.expr(robot_name),
                lambda m: w.on_joints(codec.decode(keys.STATE_JOINTS, m.payload.to_bytes())),
            )
            vel = s.declare_publisher(keys.CMD_VELOCITY.expr(robot_name))

            def drive():
                m = VelocityCommand(vx=0.10)
                while not stop.is_set():
                    m.header.seq += 1
                    vel.put(codec.encode(m))
                    stop.wait(0.1)

            threading.Thread(target=drive, daemon=True).start()
            assert wait_until(lambda: w.pose is not None, 30), stack.tail("sim")
            x0 = w.x()
            assert wait_until(lambda: w.x() - x0 > 0.05, 30), stack.tail("gait")
            pids = {n: stack.pid(n) for n in ("sim", "gait")}
            w.watchdog_seen = False
            router = stack.pid("router")
            t_kill, x_kill = time.monotonic(), w.x()
            os.kill(router, signal.SIGKILL)
            assert wait_until(lambda: stack.pid("router") not in (None, router), 20)
            t_router = time.monotonic() - t_kill
            # our own client reconnects too; the robot resumes walking
            x1 = w.x()
            assert wait_until(lambda: w.x() - x1 > 0.05, 60), (
                stack.tail("sim"),
                stack.tail("gait"),
            )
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
        finally:
            stop.set()
            s.close()
