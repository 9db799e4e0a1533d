"""Node.subscribe(direct=True): the callback on Zenoh's receiving thread, validated as ever."""

from __future__ import annotations

import json
import threading
import time

import pytest
from conftest import wait_until

from ragno.msgs import Clock, keys


@pytest.mark.parametrize("direct", [False, True])
def test_a_direct_callback_runs_on_zenohs_thread_and_still_gets_only_valid_messages(
    robot_name, direct
):
    """direct: no Python thread of zenoh-python's own is woken for the message (the
    callback runs on a thread Python did not start); either way a malformed payload is
    rejected and counted, and the valid ones come in order."""
    import zenoh
    from local_stack import free_port

    from ragno.runtime.node import Node, NodeOptions

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    opts = NodeOptions(robot=robot_name, listen=[endpoint], multicast=False)
    key = keys.SIM_CLOCK.expr(robot_name)
    got, threads = [], set()

    def on_clock(msg):
        got.append(msg.tick)
        threads.add(isinstance(threading.current_thread(), threading._DummyThread))

    with Node("directtest", opts, install_signals=False) as node:
        node.subscribe(keys.SIM_CLOCK, on_clock, direct=direct)
        conf = zenoh.Config()
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        with zenoh.open(conf) as sender:
            time.sleep(0.5)  # the link up
            for k in range(1, 6):
                clk = Clock(tick=k, sim_time=0.02 * k, lockstep=True)
                clk.header.seq = k
                sender.put(key, clk.SerializeToString())
            sender.put(key, b"\xff\xfe not protobuf")
            assert wait_until(lambda: len(got) == 5 and node.rejected.get(key) == 1, 5)
    assert got == [1, 2, 3, 4, 5]
    assert threads == {direct}
