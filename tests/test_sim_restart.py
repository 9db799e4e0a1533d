"""The issue-16 reproduction on the real stack: kill -9 the sim mid-walk; the launcher
restarts it, its clock begins again at zero, and the gait follows the new clock at once
(its commands stamped on it) and the robot walks again, instead of freezing at the old
sim's clock until the new one passes it."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest
from conftest import REPO, wait_until
from local_stack import Watch, free_port, router_client, stack_env

from ragno.launch.launcher import Stack
from ragno.msgs import JointCommand, JointState, VelocityCommand, keys
from ragno.msgs.stamps import stamp_s
from ragno.runtime import codec

OLD_RUN_S = 3.0  # sim time the first sim runs at least: the gait's old clock is this far ahead
STAMP_TOL_S = 0.5  # a command stamped on the robot's clock is this close to its state


@pytest.mark.slow
def test_kill_sim_the_gait_follows_the_new_clock(tmp_path, robot_name):
    port = free_port()
    env = stack_env(robot_name, port)
    w = Watch()
    last = {"state": None, "cmd": None}

    def on_state(m: JointState) -> None:
        w.on_joints(m)
        last["state"] = stamp_s(m)

    def on_cmd(m: JointCommand) -> None:
        last["cmd"] = stamp_s(m)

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

            def sub(spec, fn):
                return s.declare_subscriber(
                    spec.expr(robot_name),
                    lambda smp: fn(codec.decode(spec, smp.payload.to_bytes())),
                )

            subs = [
                sub(keys.TRUTH_POSE, w.on_pose),
                sub(keys.STATE_JOINTS, on_state),
                sub(keys.CMD_JOINTS, on_cmd),
            ]
            vel = s.declare_publisher(keys.CMD_VELOCITY.expr(robot_name))

            def drive():
                m = VelocityCommand(vx=0.10)
                while not stop.is_set():
                    m.header.seq += 1
                    vel.put(codec.encode(m))
                    stop.wait(0.1)

            driver = threading.Thread(target=drive, daemon=True)
            driver.start()
            assert wait_until(lambda: (last["state"] or 0) > OLD_RUN_S, 60), stack.tail("sim")
            x0 = w.x()
            assert wait_until(lambda: w.x() - x0 > 0.03, 30), stack.tail("gait")

            sim_pid, gait_pid = stack.pid("sim"), stack.pid("gait")
            t_kill = time.monotonic()
            os.kill(sim_pid, signal.SIGKILL)
            assert wait_until(lambda: stack.pid("sim") not in (None, sim_pid), 20)
            # the new sim's clock: from zero, behind the old one
            assert wait_until(lambda: (last["state"] or 1e9) < OLD_RUN_S - 1.0, 30), stack.tail(
                "sim"
            )
            # the gait's commands are on the new clock (frozen at the old one before)
            assert wait_until(lambda: abs(last["cmd"] - last["state"]) < STAMP_TOL_S, 10), (
                last,
                stack.tail("gait"),
            )
            t_follow = time.monotonic() - t_kill
            x1 = w.x()
            assert wait_until(lambda: w.x() - x1 > 0.03, 30), (
                f"the robot does not walk on the new sim ({last})\n" + "\n".join(stack.tail("gait"))
            )
            print(
                f"\nsim killed: new sim and gait on its clock {t_follow:.1f} s later, "
                f"walking 3 cm on it {time.monotonic() - t_kill:.1f} s after the kill"
            )
            assert stack.pid("gait") == gait_pid  # followed, not restarted
            assert any("time went back" in line for line in stack.tail("gait"))
        finally:
            stop.set()
            for x in subs:
                x.undeclare()
            s.close()
