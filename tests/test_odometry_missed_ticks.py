"""Real time: the gait's odometry when it misses robot ticks is as good as when it misses none.

A real-time gait that runs late skips robot ticks: it then reads only the latest state,
and the IMU readings of the ticks it skipped came in between. The walk below is the gait
engine, the MuJoCo sim and the gait service's own `RobotState` and `Outputs` odometry in
one process, the state delayed on purpose and gait ticks dropped at random (seeded); the
odometry's error against the sim's truth at the end is compared with the same walk's when
no tick is dropped.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from ragno.services.gait.outputs import Outputs, joint_command
from ragno.services.gait.state import RobotState

from ragno.gait import GaitEngine, GaitSettings, Odometry
from ragno.msgs import Imu, keys
from ragno.runtime import codec
from ragno.scenario import load_scenario

SECONDS = 14.0


def _scenario(tmp_path):
    """A tripod walk with turns both ways and speeds changing, as a planner commands."""
    rng = np.random.default_rng(7)
    lines = ["name: missed-ticks", "description: turns", "terrain: {kind: flat}", "timeline:"]
    t = 0.5
    while t < SECONDS - 1.0:
        vx, wz = rng.uniform(0.05, 0.14), rng.uniform(-0.4, 0.4)
        lines.append(f"  - {{t: {t:.2f}, velocity: {{vx: {vx:.3f}, wz: {wz:.2f}}}}}")
        t += rng.uniform(0.8, 2.5)
    lines.append(f"duration: {SECONDS}")
    path = tmp_path / "turns.yaml"
    path.write_text("\n".join(lines) + "\n")
    return load_scenario(path)


def _walk(sc, drop: float, lag: int, seed: int = 1) -> dict:
    """The walk in real time's way (the gait reads the latest state, its command reaches
    the robot `lag` ticks later, a share `drop` of its ticks missed): the odometry's
    error at the end against the truth."""
    from ragno.twin import state
    from ragno.twin.engine import SimEngine

    rng = np.random.default_rng(seed)
    eng = GaitEngine(GaitSettings())
    sim = SimEngine(sc)
    robot = RobotState()
    out = Outputs.__new__(Outputs)  # its odometry only: no node, nothing published
    out.engine, out.odom, out._t_odom = eng, Odometry(), None
    vec = np.empty(state.SIZE)
    timeline = [ev.velocity for ev in sc.timeline if ev.velocity is not None]
    times = [ev.t for ev in sc.timeline if ev.velocity is not None]
    pending: list[tuple[int, object]] = []
    seq = dropped = 0
    for k in range(1, int(round(sc.duration / sim.period)) + 1):
        while pending and pending[0][0] <= k:
            sim.apply(pending.pop(0)[1])
        state.fill(sim, vec, True, 0.0)
        msgs = state.payloads(vec, state.header_for(vec, k))
        robot.on_joints(codec.decode(keys.STATE_JOINTS, msgs[0]))
        robot.on_contacts(codec.decode(keys.STATE_CONTACTS, msgs[1]))
        robot.on_imu(codec.decode(keys.STATE_IMU, msgs[2]))
        t = codec.decode(keys.SIM_CLOCK, msgs[4]).sim_time
        if k > 1 and rng.random() < drop:
            dropped += 1
        else:
            seen = sim.body_pose()  # the truth of the state this tick reads
            while times and times[0] <= t + 1e-9:
                times.pop(0)
                v = timeline.pop(0)
                eng.set_velocity(v.vx, v.vy, v.wz)
            sn = robot.sensors(t, False, eng.s.state_timeout)
            tick = eng.step(t, sn)
            seq += 1
            cmd = joint_command(tick, seq)
            cmd.header.stamp.FromNanoseconds(int(round(t * 1e9)))
            cmd.header.seq = seq
            robot.sent(seq, t)
            out._odometry(tick, t, sn)
            pending.append((k + 1 + lag, cmd))
        sim.step()
    # against the truth of the last state the odometry saw: a missed last tick leaves it a
    # few ticks old, and the walk may end turning at 0.4 rad/s (0.46 deg a tick)
    p, o = seen, out.odom
    return {
        "dropped": dropped,
        "walked": math.hypot(p[0], p[1]),
        "error_m": math.hypot(p[0] - o.x, p[1] - o.y),
        "yaw_error_deg": abs(math.degrees((o.yaw - p[5] + math.pi) % (2 * math.pi) - math.pi)),
    }


@pytest.fixture(scope="module")
def undropped(tmp_path_factory):
    sc = _scenario(tmp_path_factory.mktemp("turns"))
    return sc, _walk(sc, 0.0, 2)


@pytest.mark.parametrize("drop, lag", [(0.3, 2), (0.3, 3), (0.5, 0)])
def test_the_odometry_with_missed_ticks_is_as_good_as_without(undropped, drop, lag):
    sc, ref = undropped
    got = _walk(sc, drop, lag)
    assert got["dropped"] > 0.8 * drop * SECONDS / 0.02, got
    assert got["walked"] > 0.6, got  # it walked, and turned (the walk differs: its ticks)
    # the gyro's yaw over the readings of every robot tick, skipped or not: integrated
    # from the one reading a tick saw (the old way) these walks ended 4-29 deg off, not
    # 0.1. (With lag 3 and half the ticks missed the jerky walk slips, and the heading's
    # walking bias samples take the slip in: 4 deg; that is the bias learning's matter.)
    assert got["yaw_error_deg"] <= ref["yaw_error_deg"] + 1.5, (got, ref)
    assert got["error_m"] <= max(2 * ref["error_m"], ref["error_m"] + 0.05), (got, ref)


def _imu(t: float, gyro_z: float) -> Imu:
    m = Imu(gyro_z=gyro_z)
    m.header.stamp.FromNanoseconds(int(round(t * 1e9)))
    return m


def test_a_real_time_tick_gets_the_mean_gyro_of_every_reading_since_the_last():
    robot = RobotState()
    for k in range(1, 50):  # the robot's readings while the gait service started
        robot.on_imu(_imu(0.02 * k - 0.96, 0.1))
    robot.on_imu(_imu(0.02, 0.1))
    first = robot.sensors(0.02, False, 0.5)
    assert first.gyro_dt == 0.0  # those before the first tick are not the gait's
    for k, g in ((2, 0.2), (3, 0.4), (4, 0.6)):  # three ticks while the gait was busy
        robot.on_imu(_imu(0.02 * k, g))
    sn = robot.sensors(0.08, False, 0.5)
    assert sn.gyro_dt == pytest.approx(0.06)
    assert sn.gyro_z == pytest.approx(0.4)
    again = robot.sensors(0.085, False, 0.5)  # no new reading: no robot time to add
    assert again.gyro_dt == 0.0 and again.gyro_z == 0.6
    robot.on_imu(_imu(0.5, 1.0))  # after a stall (> GYRO_GAP): not integrated over it
    assert robot.sensors(0.5, False, 0.5).gyro_dt == 0.0
    # lockstep: the tick's one reading, on the tick's dt (the engine's)
    robot.on_imu(_imu(0.52, 0.3))
    ls = robot.sensors(0.52, True, 0.5)
    assert ls.gyro_dt is None and ls.gyro_z == 0.3


def test_a_tick_with_no_new_gyro_reading_leaves_the_heading_and_its_bias():
    from ragno.gait.heading import HeadingHold

    h = HeadingHold()
    h.update(0.02, 0.1, 0.0, False, True, 1.0, gyro_dt=0.04)
    yaw, bias = h.yaw, h.bias
    h.update(0.02, 0.1, 0.0, False, True, 1.0, gyro_dt=0.0)
    assert (h.yaw, h.bias) == (yaw, bias)
    # the same readings taken one tick each or two at once turn the heading alike
    one, two = HeadingHold(), HeadingHold()
    one.bias = two.bias = 0.01
    for g in (0.2, 0.4):
        one.update(0.02, g, 0.0, True, False, 1.0, gyro_dt=0.02)
    two.update(0.04, 0.3, 0.0, True, False, 1.0, gyro_dt=0.04)
    assert two.yaw == pytest.approx(one.yaw, abs=1e-12)


if __name__ == "__main__":  # the figures, for docs/timing.md
    import pathlib
    import tempfile

    s = _scenario(pathlib.Path(tempfile.mkdtemp()))
    for d, lag in ((0.0, 2), (0.3, 2), (0.5, 3)):
        t0 = time.perf_counter()
        print(d, lag, _walk(s, d, lag), f"{time.perf_counter() - t0:.1f} s")
