"""The sim's physics process and the Node inbox: crash and stop, live params, framing, decoding."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time

import numpy as np
import pytest
import zenoh
from conftest import wait_until
from ragno.services.sim.channel import Channel
from ragno.services.sim.worker import PipePort
from test_sim_service import Sim, free_port

from ragno.cli.params import query
from ragno.msgs import FootContacts, JointCommand, keys
from ragno.runtime.node import Node
from ragno.runtime.options import NodeOptions
from ragno.twin import state


def _worker_pid(sim: Sim) -> int:
    """The physics process: the sim's only child running ragno.services.sim.worker."""

    def find() -> int | None:
        for name in os.listdir("/proc"):
            if not name.isdigit():
                continue
            try:
                with open(f"/proc/{name}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
                with open(f"/proc/{name}/cmdline", "rb") as f:
                    cmd = f.read()
            except OSError:
                continue
            if ppid == sim.proc.pid and b"ragno.services.sim.worker" in cmd:
                return int(name)
        return None

    assert wait_until(lambda: find() is not None, 20.0), sim.output()
    return find()


def test_a_dead_physics_process_ends_the_service_with_an_error(tmp_path):
    sim = Sim(tmp_path)
    try:
        sim.get(keys.SIM_CLOCK)
        os.kill(_worker_pid(sim), signal.SIGKILL)
        assert wait_until(lambda: sim.proc.poll() is not None, 15.0), sim.output()
        assert sim.proc.returncode == 1
        assert "physics process ended without finishing" in sim.output()
    finally:
        sim.close()


def test_sigterm_stops_the_physics_process_too(tmp_path):
    sim = Sim(tmp_path)
    try:
        sim.get(keys.SIM_CLOCK)
        worker = _worker_pid(sim)
        sim.proc.send_signal(signal.SIGTERM)
        assert wait_until(lambda: sim.proc.poll() is not None, 15.0), sim.output()
        assert sim.proc.returncode == 0, sim.output()
        assert (
            not os.path.exists(f"/proc/{worker}")
            or open(f"/proc/{worker}/stat").read().split()[2] == "Z"
        )
    finally:
        sim.close()


def test_live_parameters_reach_the_physics_process(tmp_path):
    sim = Sim(tmp_path)
    try:
        sim.get(keys.SIM_CLOCK)
        session = sim.node.session

        def sim_seconds_per_wall_second() -> float:
            t0, w0 = sim.get(keys.SIM_CLOCK).sim_time, time.monotonic()
            time.sleep(1.0)
            return (sim.get(keys.SIM_CLOCK).sim_time - t0) / (time.monotonic() - w0)

        assert 0.6 < sim_seconds_per_wall_second() < 1.4
        body = query(session, sim.robot, "sim", {"realtime_factor": 3.0}, 5.0)
        assert body["params"]["realtime_factor"] == 3.0
        assert 2.0 < sim_seconds_per_wall_second() < 4.0
        with pytest.raises(ValueError, match="cannot change while running"):
            query(session, sim.robot, "sim", {"timestep": 0.001}, 5.0)
    finally:
        assert sim.close() == 0, sim.output()


def test_channel_frames_whole_messages_big_and_small():
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    port, far = PipePort(Channel(a)), Channel(b)
    jpeg = bytes(range(256)) * 2000  # 512 kB: over the socket buffer
    sender = threading.Thread(target=port.image, args=(jpeg, 1.25))
    sender.start()  # blocks until the far side reads
    got: list[bytes] = []
    while not got:
        got = far.receive(1.0)
    sender.join(5.0)
    vec = np.arange(state.SIZE, dtype=float)
    port.publish(vec)
    got += far.receive(1.0)
    assert [m[:1] for m in got] == [b"I", b"T"]
    assert got[0][9:] == jpeg
    assert np.array_equal(np.frombuffer(got[1], np.float64, state.SIZE, 1), vec)
    far.send(b"C" + JointCommand(tick=7, hold=True).SerializeToString())
    far.send(b"Q")
    assert port.wait_command(1.0).tick == 7 and port.stopping
    far.close()
    assert port.commands() == [] and port.gone  # a closed end reads as gone


def test_what_comes_with_the_configuration_is_handled_not_dropped():
    """The service may send the gait's liveliness, a command and live settings right
    behind the configuration, in one read: none of it is lost, the settings wait for the
    loop that takes them."""
    import json

    from ragno.services.sim import worker

    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    port, far = PipePort(Channel(a)), Channel(b)
    far.send(b"G" + json.dumps({"lockstep": True}).encode())
    far.send(b"V\x01")
    far.send(b"C" + JointCommand(tick=3, hold=True).SerializeToString())
    far.send(b"P" + json.dumps({"realtime_factor": 2.0}).encode())
    time.sleep(0.1)  # all four in the socket: one read takes them
    cfg = worker._settings(port)
    assert cfg.lockstep and port.gait_alive
    assert port.wait_command(0.5).tick == 3
    taken = []
    port.on_params = taken.append
    port.params(None)
    assert taken == [{"realtime_factor": 2.0}]
    far.close()


def test_inbox_decodes_in_the_reader_and_counts_rejects(robot_name):
    opts = dict(robot=robot_name, multicast=False)
    port = free_port()
    with (
        Node(
            "inboxtest",
            NodeOptions(listen=[f"tcp/127.0.0.1:{port}"], **opts),
            install_signals=False,
        ) as reader,
        Node(
            "inboxsend",
            NodeOptions(connect=[f"tcp/127.0.0.1:{port}"], **opts),
            install_signals=False,
        ) as sender,
    ):
        box = reader.inbox(keys.STATE_CONTACTS)
        pub = sender.session.declare_publisher(
            keys.STATE_CONTACTS.expr(robot_name),
            reliability=zenoh.Reliability.RELIABLE,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        time.sleep(0.5)
        good = FootContacts(contact=[True] * 6)
        good.header.seq = 1
        pub.put(good.SerializeToString())
        pub.put(b"\xff not protobuf")
        good.header.seq = 2
        pub.put(good.SerializeToString())
        assert box.get(5.0).header.seq == 1
        # drained until seq 2 is in: the garbage between them can be in the box first
        got: list[int] = []
        assert wait_until(lambda: got.extend(m.header.seq for m in box.drain()) or got, 5.0)
        assert got == [2]  # the garbage is not
        assert reader.rejected[keys.STATE_CONTACTS.expr(robot_name)] == 1
        t0 = time.monotonic()
        assert box.get(0.2) is None and time.monotonic() - t0 >= 0.19


def test_the_physics_process_started_by_hand_says_what_it_is():
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "ragno.services.sim.worker", "--fd", "57"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "not a socket" in r.stderr and "ragno sim" in r.stderr


def test_the_physics_process_never_outlives_a_killed_service(tmp_path):
    sim = Sim(tmp_path)
    try:
        sim.get(keys.SIM_CLOCK)
        worker = _worker_pid(sim)
        sim.proc.kill()  # no chance to say stop
        sim.proc.wait(10)

        def gone() -> bool:
            try:
                with open(f"/proc/{worker}/stat") as f:
                    return f.read().rsplit(")", 1)[1].split()[0] == "Z"
            except OSError:
                return True

        assert wait_until(gone, 10.0), "the physics process is still running"
    finally:
        sim.close()
