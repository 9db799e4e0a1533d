"""The sim service over Zenoh: the robot contract in real time, bad commands, watchdog, lockstep."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from conftest import RAGNO, wait_until
from local_stack import free_port

from ragno.msgs import JointCommand, keys
from ragno.robot.geometry import neutral_stance
from ragno.runtime.node import Node
from ragno.runtime.options import NodeOptions

REPO = Path(__file__).resolve().parent.parent


class Sim:
    """`ragno sim` in a subprocess, listening on its own port, and a client Node on it."""

    def __init__(self, tmp: Path, *args: str):
        self.robot = f"t{uuid.uuid4().hex[:10]}"
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        env = {**os.environ, "RAGNO_ROBOT": self.robot, "RAGNO_ZENOH_MULTICAST": "0"}
        self.log = tmp / f"sim-{self.robot}.log"
        self._out = open(self.log, "wb")
        self.proc = subprocess.Popen(
            [RAGNO, "sim", "--listen", self.endpoint, *args],
            env=env,
            stdout=self._out,
            stderr=subprocess.STDOUT,
            cwd=REPO,
        )
        self.node = Node(
            "simtest",
            NodeOptions(robot=self.robot, connect=[self.endpoint], multicast=False),
            install_signals=False,
        )
        self.node.open()
        self.latest = {
            k.name: self.node.latest(k)
            for k in (
                keys.STATE_JOINTS,
                keys.STATE_CONTACTS,
                keys.STATE_IMU,
                keys.TRUTH_POSE,
                keys.SIM_CLOCK,
            )
        }
        self.cmd = self.node.publisher(keys.CMD_JOINTS)

    def get(self, spec, timeout: float = 10.0):
        holder = self.latest[spec.name]
        assert wait_until(lambda: holder.get() is not None, timeout), self.output()
        return holder.get()

    def output(self) -> str:
        self._out.flush()
        return self.log.read_text(errors="replace")

    def close(self) -> int | None:
        self.node.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._out.close()
        return self.proc.returncode


def stance_command(lift: dict[int, float] | None = None, **kw) -> JointCommand:
    from ragno.robot import kinematics

    feet = neutral_stance()
    for leg, dz in (lift or {}).items():
        feet[leg, 2] += dz
    return JointCommand(position=kinematics.joints_from_feet_body(feet).tolist(), **kw)


def stamp(msg) -> float:
    return msg.header.stamp.ToNanoseconds() * 1e-9


# ------------------------------------------------------------------------- real time
@pytest.fixture(scope="module")
def rt(tmp_path_factory):
    sim = Sim(tmp_path_factory.mktemp("simrt"), "--watchdog-ms", "250")
    yield sim
    rc = sim.close()
    assert rc == 0, sim.output()


def send_for(sim: Sim, cmd: JointCommand, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sim.cmd.put(cmd)
        time.sleep(0.02)


def test_realtime_publishes_the_robot_contract(rt):
    js = rt.get(keys.STATE_JOINTS)
    contacts = rt.get(keys.STATE_CONTACTS)
    clock = rt.get(keys.SIM_CLOCK)
    assert len(js.position) == 18 and len(js.blocked) == 6 and len(js.effort) == 18
    assert js.supply_current_a > 0.5
    assert not clock.lockstep and clock.tick >= 1
    imu, pose = rt.get(keys.STATE_IMU), rt.get(keys.TRUTH_POSE)
    assert abs(imu.roll) < 0.02 and abs(imu.pitch) < 0.02
    assert pose.source == "ground_truth" and abs(pose.z - 0.073) < 0.005
    assert stamp(clock) < 3600  # sim time, not wall time
    n0, t0 = rt.latest["SIM_CLOCK"].count, clock.sim_time
    time.sleep(1.0)
    rate = rt.latest["SIM_CLOCK"].count - n0
    assert 35 <= rate <= 60, rate  # 50 Hz, paced to the wall clock
    assert 0.7 < rt.get(keys.SIM_CLOCK).sim_time - t0 < 1.3
    assert all(contacts.contact)


@pytest.mark.parametrize("where", ["--physics-process", "--no-physics-process"])
def test_realtime_puts_every_tick_in_order_and_the_last_one(tmp_path, where):
    sim = Sim(tmp_path, where, "--duration", "1.0")
    seen: dict[int, list[str]] = {}
    lock = threading.Lock()

    def record(kind):
        def on(msg) -> None:
            with lock:
                seen.setdefault(msg.header.stamp.ToNanoseconds(), []).append(kind)

        return on

    for kind, spec in (
        ("joints", keys.STATE_JOINTS),
        ("contacts", keys.STATE_CONTACTS),
        ("imu", keys.STATE_IMU),
        ("clock", keys.SIM_CLOCK),
    ):
        sim.node.subscribe(spec, record(kind))
    try:
        assert wait_until(lambda: sim.proc.poll() is not None, 30.0), sim.output()
        assert sim.proc.returncode == 0, sim.output()
        time.sleep(0.3)
        clock = sim.get(keys.SIM_CLOCK)
        assert not clock.lockstep and abs(clock.sim_time - 1.0) < 1e-9  # the final tick
        with lock:
            ticks = {ns: sorted(kinds) for ns, kinds in seen.items() if "clock" in kinds}
        assert len(ticks) >= 5, len(ticks)  # the client connects late
        for ns, kinds in ticks.items():
            assert kinds == ["clock", "contacts", "imu", "joints"], (ns, kinds)
        assert np.allclose(np.diff(sorted(ticks)), 0.02e9)
    finally:
        sim.close()


def test_a_lifted_foot_reads_open_a_pressed_one_closed(rt):
    lift = stance_command({1: 0.03})
    send_for(rt, lift, 0.6)
    assert wait_until(
        lambda: list(rt.get(keys.STATE_CONTACTS).contact) == [True, False, True, True, True, True],
        3.0,
    )
    send_for(rt, stance_command(), 0.6)
    assert wait_until(lambda: all(rt.get(keys.STATE_CONTACTS).contact), 3.0)


def test_nan_garbage_and_out_of_range_commands_are_rejected_and_the_sim_goes_on(rt):
    send_for(rt, stance_command(), 0.3)
    key = keys.CMD_JOINTS.expr(rt.robot)
    before = rt.get(keys.STATE_JOINTS).commands_rejected
    pose0 = rt.get(keys.TRUTH_POSE)
    nan = stance_command()
    nan.position[4] = float("nan")
    nan.header.seq = 1
    far = stance_command()
    far.position[2] = 3.0
    far.header.seq = 2
    for payload in (nan.SerializeToString(), b"\xff\xfe garbage \x00\x01", far.SerializeToString()):
        rt.node.session.put(key, payload)
    assert wait_until(lambda: rt.get(keys.STATE_JOINTS).commands_rejected >= before + 3, 3.0), (
        rt.output()
    )
    tick = rt.get(keys.SIM_CLOCK).tick
    time.sleep(0.3)
    assert rt.get(keys.SIM_CLOCK).tick > tick + 5  # still running
    pose = rt.get(keys.TRUTH_POSE)
    assert abs(pose.z - pose0.z) < 0.003 and abs(pose.roll) < 0.02 and abs(pose.pitch) < 0.02
    assert rt.proc.poll() is None
    assert "rejected" in rt.output()


def test_watchdog_trips_and_holds_the_pose(rt):
    send_for(rt, stance_command(), 0.5)
    assert not rt.get(keys.STATE_JOINTS).watchdog_tripped
    # Commands stop: within 250 ms of sim time the watchdog trips and the pose holds.
    assert wait_until(lambda: rt.get(keys.STATE_JOINTS).watchdog_tripped, 2.0)
    q0 = np.asarray(rt.get(keys.STATE_JOINTS).position)
    z0 = rt.get(keys.TRUTH_POSE).z
    time.sleep(0.6)
    js = rt.get(keys.STATE_JOINTS)
    assert js.watchdog_tripped
    assert np.abs(np.asarray(js.position) - q0).max() < 0.02
    assert abs(rt.get(keys.TRUTH_POSE).z - z0) < 0.002
    send_for(rt, stance_command(), 0.2)
    assert wait_until(lambda: not rt.get(keys.STATE_JOINTS).watchdog_tripped, 2.0)


# -------------------------------------------------------------------------- lockstep
class ScriptedGait:
    """The other side of the lockstep protocol: answers each sim/clock tick with a
    sinusoidal tripod walk corrected by the tick's own inclinometer reading."""

    def __init__(self, sim: Sim, ticks: int | None = None):
        from scripted import tripod_feet

        self.sim, self.limit, self.tripod_feet = sim, ticks, tripod_feet
        self.lock = threading.Condition()
        self.imu: dict[int, object] = {}
        self.joints_stamps: set[int] = set()
        self.truth: dict[int, tuple] = {}
        self.answered: list[int] = []
        self.order: list[tuple[str, int]] = []
        self.errors: list[str] = []
        n = sim.node
        n.subscribe(keys.STATE_JOINTS, lambda m: self._state("joints", m))
        n.subscribe(keys.STATE_CONTACTS, lambda m: self._state("contacts", m))
        n.subscribe(keys.STATE_IMU, lambda m: self._state("imu", m))
        n.subscribe(keys.TRUTH_POSE, self._truth)
        n.subscribe(keys.SIM_CLOCK, self._clock)

    def _state(self, kind: str, msg) -> None:
        ns = msg.header.stamp.ToNanoseconds()
        with self.lock:
            self.order.append((kind, ns))
            if kind == "imu":
                self.imu[ns] = msg
            self.lock.notify_all()

    def _truth(self, m) -> None:
        with self.lock:
            self.truth[m.header.stamp.ToNanoseconds()] = (m.x, m.y, m.z, m.roll, m.pitch, m.yaw)

    def _clock(self, clock) -> None:
        from ragno.robot import kinematics

        ns = clock.header.stamp.ToNanoseconds()
        with self.lock:
            self.order.append(("clock", ns))
            if not self.lock.wait_for(lambda: ns in self.imu, timeout=2.0):
                self.errors.append(f"tick {clock.tick}: no imu with its stamp")
                return
            imu = self.imu[ns]
            if self.limit is not None and len(set(self.answered)) >= self.limit:
                return
        feet, _ = self.tripod_feet(clock.sim_time, vx=0.08)
        # Feedback from the sensors of this very tick: lockstep must pair them right.
        # (levelling: a nose-down pitch lowers the front feet, a left-up roll raises the left)
        feet[:, 2] += 0.2 * (imu.roll * feet[:, 1] - imu.pitch * feet[:, 0])
        q, _ = kinematics.joints_from_feet_body(feet, raise_on_error=False)
        q = np.where(np.isfinite(q), q, kinematics.standing_joints())
        q = np.clip(q, kinematics.JOINT_LIMITS_18[:, 0], kinematics.JOINT_LIMITS_18[:, 1])
        self.sim.cmd.put(JointCommand(position=q.tolist(), tick=clock.tick), stamp=clock.sim_time)
        with self.lock:
            self.answered.append(clock.tick)


def test_lockstep_protocol(tmp_path):
    sim = Sim(
        tmp_path,
        "--lockstep",
        "--lockstep-resend",
        "0.2",
        "--lockstep-timeout",
        "0.5",
        "--watchdog-ms",
        "100",
    )
    try:
        imus, joints = [], []
        sim.node.subscribe(
            keys.STATE_IMU, lambda m: imus.append((m.accel_x, m.accel_y, m.gyro_z, m.roll))
        )
        sim.node.subscribe(keys.STATE_JOINTS, lambda m: joints.append(list(m.position)))
        first = sim.get(keys.SIM_CLOCK)
        time.sleep(0.6)  # nobody answers: time stands still
        clock = sim.get(keys.SIM_CLOCK)
        assert first.lockstep and clock.tick == 1 and clock.sim_time == 0.0
        assert sim.latest["SIM_CLOCK"].count >= 3  # tick 1 republished while waiting
        # The same readings each time (noise is not drawn again), so a slow gait does
        # not change a lockstep run.
        assert len(imus) >= 3 and len(set(imus)) == 1, imus
        assert len({tuple(q) for q in joints}) == 1, joints
        # A real-time command (tick 0) and a wrong tick are stale, not applied.
        sim.cmd.put(stance_command(tick=0))
        sim.cmd.put(stance_command(tick=7))
        time.sleep(0.3)
        assert sim.get(keys.SIM_CLOCK).tick == 1
        gait = ScriptedGait(sim, ticks=20)
        assert wait_until(lambda: sim.get(keys.SIM_CLOCK).tick >= 21, 10.0), sim.output()
        time.sleep(0.2)
        with gait.lock:
            order = list(gait.order)
        # Every tick's clock comes with joints, contacts and imu of the same stamp. (The
        # sim sends them in that order in one batch, but Zenoh runs the callbacks of
        # different keys on several threads, so a receiver must match by stamp.)
        by_stamp: dict[int, set[str]] = {}
        for kind, ns in order:
            by_stamp.setdefault(ns, set()).add(kind)
        for ns, kinds in by_stamp.items():
            if ns > 0 and "clock" in kinds:
                assert kinds == {"joints", "contacts", "imu", "clock"}, (ns, kinds)
        stamps = sorted({ns for k, ns in order if k == "clock"})
        assert np.allclose(np.diff(stamps[:21]), 0.02e9)
        # The gait stopped answering at tick 21: after the timeout the sim goes on.
        assert wait_until(lambda: sim.get(keys.SIM_CLOCK).tick >= 23, 5.0)
        assert wait_until(lambda: sim.get(keys.STATE_JOINTS).watchdog_tripped, 5.0)
        assert not gait.errors, gait.errors
        health = {}
        sim.node.subscribe(keys.HEALTH, lambda h: health.update(h.stats), service="sim")
        assert wait_until(lambda: health.get("commands_stale", 0) >= 2, 3.0), health
        assert health["lockstep_timeouts"] >= 1
    finally:
        assert sim.close() == 0, sim.output()


def lockstep_walk(tmp_path: Path, seconds: float) -> dict[int, tuple]:
    sim = Sim(tmp_path, "--lockstep", "--duration", str(seconds), "--lockstep-resend", "0.2")
    try:
        gait = ScriptedGait(sim)
        assert wait_until(lambda: sim.proc.poll() is not None, 60.0), sim.output()
        assert sim.proc.returncode == 0, sim.output()
        time.sleep(0.3)
        assert not gait.errors, gait.errors
        with gait.lock:
            return dict(gait.truth)
    finally:
        sim.close()


@pytest.mark.slow
def test_lockstep_gives_the_same_walk_on_an_idle_and_a_loaded_machine(tmp_path):
    idle = lockstep_walk(tmp_path, 2.0)
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        loaded = lockstep_walk(tmp_path, 2.0)
    finally:
        busy.kill()
        busy.wait()
    end = int(round(2.0e9))
    assert end in idle and end in loaded, (max(idle), max(loaded))
    common = sorted(set(idle) & set(loaded))
    assert len(common) > 90  # ~101 ticks, truth may drop a few
    diff = max(np.abs(np.subtract(idle[t], loaded[t])).max() for t in common)
    assert diff <= 1e-9, diff
    assert idle[end][0] > 0.05  # it did walk


# ------------------------------------------------------------------------- CLI, camera
def test_cli_errors_for_missing_and_bad_scenarios(tmp_path):
    r = subprocess.run(
        [RAGNO, "sim", "--scenario", str(tmp_path / "missing.yaml")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "no such scenario file" in r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: b\nduration: 5\nterrain: {kind: slope, angle_deg: 95}\n")
    r = subprocess.run(
        [RAGNO, "sim", "--scenario", str(bad)], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and f"{bad}:3:" in r.stderr and "angle_deg" in r.stderr


@pytest.mark.slow
def test_camera_publishes_jpeg_frames(tmp_path):
    import cv2

    # Big frames (tens of kB) cross from the physics process whole (the 512 kB case is
    # tests/test_sim_process.py).
    sim = Sim(
        tmp_path,
        "--camera",
        "--camera-width",
        "1280",
        "--camera-height",
        "960",
        "--jpeg-quality",
        "100",
        "--camera-rate",
        "5",
        "--scenario",
        str(REPO / "scenarios" / "steps.yaml"),
    )
    try:
        img = sim.node.latest(keys.CAMERA_IMAGE)
        # make test installs Mesa's EGL: no frames is a failure, not a skip.
        assert wait_until(lambda: img.get() is not None, 30.0), sim.output()
        msg = img.get()
        assert msg.format == "jpeg" and msg.frame_id == "camera"
        frame = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        assert frame.shape == (960, 1280, 3) and len(msg.data) > 50_000, len(msg.data)
        t = msg.timestamp.ToNanoseconds() * 1e-9
        assert t < 3600 and math.isclose(t * 5, round(t * 5), abs_tol=1e-6)  # sim time
    finally:
        assert sim.close() == 0, sim.output()


def test_lockstep_waits_for_a_slow_gait_that_is_alive_and_goes_on_without_a_dead_one(tmp_path):
    """A lockstep sim waits past its timeout while the gait's liveliness token answers (a
    long search in a gait tick, a loaded host: stepping on the old targets would make the
    run another run), and after its timeout goes on once the gait is gone."""
    sim = Sim(tmp_path, "--lockstep", "--lockstep-resend", "0.2", "--lockstep-timeout", "0.5")
    gait = Node(
        "gait",
        NodeOptions(robot=sim.robot, connect=[sim.endpoint], multicast=False),
        install_signals=False,
    )
    try:
        gait.open()
        cmd = gait.publisher(keys.CMD_JOINTS)
        slow_tick, held = 5, {}

        def answer(clock) -> None:
            if clock.tick == slow_tick and "from" not in held:
                held["from"] = time.monotonic()
                time.sleep(2.0)  # four timeouts, the token alive all along
                held["until"] = time.monotonic()
            if clock.tick <= slow_tick + 3:
                cmd.put(stance_command(tick=clock.tick), stamp=clock.sim_time)

        gait.subscribe(keys.SIM_CLOCK, answer)
        gait.ready()
        assert wait_until(lambda: sim.get(keys.SIM_CLOCK).tick == slow_tick + 4, 20.0), sim.output()
        health = {}
        sim.node.subscribe(keys.HEALTH, lambda h: health.update(h.stats), service="sim")
        assert wait_until(lambda: "lockstep_timeouts" in health, 5.0), health
        assert health["lockstep_timeouts"] == 0, sim.output()
        assert held["until"] - held["from"] >= 1.9
        assert "the gait is alive" in sim.output()
        # the gait stops answering and goes: after the timeout the sim steps on without it
        gait.close()
        assert wait_until(lambda: sim.get(keys.SIM_CLOCK).tick >= slow_tick + 6, 10.0), sim.output()
        assert wait_until(lambda: health.get("lockstep_timeouts", 0) >= 1, 5.0), health
    finally:
        gait.close()
        assert sim.close() == 0, sim.output()
