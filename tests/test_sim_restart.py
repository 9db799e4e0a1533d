"""The issue-16 reproduction on the real stack: kill -9 the sim mid-walk; the launcher
restarts it, its clock begins again at zero, and the gait follows the new clock at once
(its commands stamped on it) and the robot walks again, instead of freezing at the old
sim's clock until the new one passes it."""

from __future__ import annotations

import os
import signal
import time

import pytest
from conftest import wait_until
from local_stack import subscribe, walking_stack

from ragno.msgs import keys
from ragno.msgs.stamps import stamp_s

OLD_RUN_S = 3.0  # sim time the first sim runs at least: the gait's old clock is this far ahead
STAMP_TOL_S = 0.5  # a command stamped on the robot's clock is this close to its state


@pytest.mark.slow
def test_kill_sim_the_gait_follows_the_new_clock(tmp_path, robot_name):
    last = {"state": None, "cmd": None}
    with walking_stack(tmp_path, robot_name, ["sim", "gait"]) as (stack, w, s):
        subs = [
            subscribe(
                s,
                keys.STATE_JOINTS,
                keys.STATE_JOINTS.expr(robot_name),
                lambda m: last.update(state=stamp_s(m)),
            ),
            subscribe(
                s,
                keys.CMD_JOINTS,
                keys.CMD_JOINTS.expr(robot_name),
                lambda m: last.update(cmd=stamp_s(m)),
            ),
        ]
        assert wait_until(lambda: (last["state"] or 0) > OLD_RUN_S, 60), stack.tail("sim")
        sim_pid, gait_pid = stack.pid("sim"), stack.pid("gait")
        t_kill = time.monotonic()
        os.kill(sim_pid, signal.SIGKILL)
        assert wait_until(lambda: stack.pid("sim") not in (None, sim_pid), 20)
        # the new sim's clock: from zero, behind the old one
        assert wait_until(lambda: (last["state"] or 1e9) < OLD_RUN_S - 1.0, 30), stack.tail("sim")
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
        for x in subs:
            x.undeclare()
