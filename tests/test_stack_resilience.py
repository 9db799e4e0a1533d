"""Losing a service mid-walk: kill -9 the gait; the robot holds, the gait restarts, walks on."""

from __future__ import annotations

import os
import signal
import threading
import time

from conftest import REPO, wait_until
from local_stack import Watch, free_port, router_client, stack_env

from ragno.launch.launcher import Stack
from ragno.msgs import Health, VelocityCommand, keys
from ragno.runtime import codec


def test_kill_gait_robot_holds_then_walks_again(tmp_path, robot_name):
    port = free_port()
    env = stack_env(robot_name, port)
    log = open(tmp_path / "stack.log", "w")
    w = Watch()
    with Stack(
        REPO / "compose.yaml",
        services=["sim", "gait", "reflex"],
        env=env,
        out=log,
        backoff=(0.5, 2.0),
    ) as stack:
        s = router_client(port)
        try:

            def sub(spec, fn, key=None):
                return s.declare_subscriber(
                    key or spec.expr(robot_name),
                    lambda smp: fn(codec.decode(spec, smp.payload.to_bytes())),
                )

            subs = [
                sub(keys.TRUTH_POSE, w.on_pose),
                sub(keys.STATE_JOINTS, w.on_joints),
                sub(
                    keys.HEALTH,
                    lambda h: w.health.append((h.service, h.state)),
                    keys.HEALTH.wildcard(robot_name),
                ),
            ]
            vel = s.declare_publisher(keys.CMD_VELOCITY.expr(robot_name))
            stop = threading.Event()

            def drive():
                m = VelocityCommand(vx=0.10)
                while not stop.is_set():
                    m.header.seq += 1
                    vel.put(codec.encode(m))
                    stop.wait(0.1)

            driver = threading.Thread(target=drive, daemon=True)
            driver.start()
            sim_pid, reflex_pid = stack.pid("sim"), stack.pid("reflex")
            assert wait_until(lambda: w.pose is not None, 30), stack.tail("sim")
            x0 = w.x()
            assert wait_until(lambda: w.x() - x0 > 0.10, 30), stack.tail("gait")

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
            assert wait_until(lambda: stack.pid("gait") not in (None, gait_pid), 20), stack.tail(
                "gait"
            )
            x1 = w.x()
            assert wait_until(lambda: w.x() - x1 > 0.10, 40), stack.tail("gait")
            assert not w.watchdog
            # The others saw a health event, nothing more: same processes, still OK.
            assert (stack.pid("sim"), stack.pid("reflex")) == (sim_pid, reflex_pid)
            states = {svc: st for svc, st in w.health if svc in ("sim", "reflex")}
            assert all(st == Health.STATE_OK for st in states.values()), states
            stop.set()
            driver.join()
            for x in subs:
                x.undeclare()
        finally:
            s.close()
    log.close()
