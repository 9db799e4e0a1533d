"""The simulated robot without I/O: standing, switches, inclinometer, reflexes, watchdog, servos."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scripted import tripod_command

from ragno.msgs import JointCommand, LegMode
from ragno.robot import kinematics
from ragno.robot.geometry import neutral_stance
from ragno.scenario import parse_scenario
from ragno.twin.engine import EngineParams, SimEngine
from ragno.twin.sensors import SensorParams
from ragno.twin.servos import HS645MG, ServoBank

SWING, STANCE, RELEASE = LegMode.LEG_MODE_SWING, LegMode.LEG_MODE_STANCE, LegMode.LEG_MODE_RELEASE


def engine(terrain: str = "{kind: flat}", **kw) -> SimEngine:
    return SimEngine(
        parse_scenario(f"name: t\nduration: 60\nterrain: {terrain}\n"), EngineParams(**kw)
    )


def feet_command(lift: dict[int, float] | None = None, modes=None, **kw) -> JointCommand:
    """Standing pose with some feet moved up (+) or down (-) in the body frame."""
    feet = neutral_stance()
    for leg, dz in (lift or {}).items():
        feet[leg, 2] += dz
    q = kinematics.joints_from_feet_body(feet)
    return JointCommand(position=q.tolist(), mode=modes or [], **kw)


def run(e: SimEngine, seconds: float, cmd: JointCommand | None = None) -> None:
    for _ in range(int(round(seconds / e.period))):
        if cmd is not None:
            assert e.apply(cmd) is None
        e.step()


def test_standing_ten_seconds_drifts_under_5_mm():
    e = engine()
    p0 = e.body_pose()
    assert e.switches.closed.all()
    run(e, 10.0, feet_command())
    drift = np.linalg.norm(e.body_pose()[:3] - p0[:3])
    assert drift < 0.005, f"drift {drift * 1000:.2f} mm"
    assert abs(e.body_pose()[2] - 0.073) < 0.003  # at the nominal height
    assert e.switches.closed.all()


def test_foot_pressed_reads_closed_lifted_reads_open():
    e = engine()
    run(e, 0.6, feet_command({1: 0.03}))  # the middle leg: the others stay loaded
    msg = e.contacts_msg()
    assert list(msg.contact) == [True, False, True, True, True, True]
    assert msg.force[1] == 0.0 and min(np.delete(msg.force, 1)) > 1.0
    run(e, 0.6, feet_command())
    assert all(e.contacts_msg().contact)
    # Hysteresis: a force between the two thresholds keeps the previous state.
    sw = e.switches
    sw.closed[:] = False
    sw.update(np.full(6, 0.8))
    assert not sw.closed.any()
    sw.closed[:] = True
    sw.update(np.full(6, 0.8))
    assert sw.closed.all()


@pytest.mark.parametrize(
    "axis,field,sign", [("x", "pitch", -1), ("y", "roll", 1), ("-x", "pitch", 1)]
)
def test_inclinometer_reads_a_10_degree_slope_within_1_degree(axis, field, sign):
    e = engine(f"{{kind: slope, angle_deg: 10, axis: {axis}}}")
    run(e, 0.5)
    readings = []
    for _ in range(10):
        run(e, 0.02)
        readings.append(getattr(e.imu_msg(), field))
    angle = math.degrees(np.mean(readings))
    assert abs(angle - sign * 10.0) < 1.0, angle
    other = "roll" if field == "pitch" else "pitch"
    assert abs(math.degrees(getattr(e.imu_msg(), other))) < 1.0
    assert e.switches.closed.all()


def test_gyro_reads_yaw_rate_plus_bias():
    e = engine(sensors=SensorParams(noise=False, gyro_bias=0.01))
    run(e, 0.2)
    assert e.imu_msg().gyro_z == pytest.approx(0.01, abs=2e-3)


def test_swing_block_freezes_the_leg_until_release():
    e = engine()
    run(e, 0.5, feet_command({0: 0.03}))
    assert not e.switches.closed[0]
    swing = [SWING, STANCE, STANCE, STANCE, STANCE, STANCE]
    for i in range(40):  # lower the swing foot 2 mm a tick
        e.apply(feet_command({0: 0.03 - 0.002 * i}, swing))
        e.step()
        if e.blocked[0]:
            break
    assert e.blocked[0] and not e.blocked[1:].any()
    frozen = e.joint_angles()[:3]
    run(e, 0.4, feet_command({0: -0.03}, swing))  # keeps pushing down: ignored
    assert np.abs(e.joint_angles()[:3] - frozen).max() < 0.02
    assert list(e.joint_state_msg().blocked) == [True] + [False] * 5
    e.apply(feet_command({}, [RELEASE] + [STANCE] * 5))
    run(e, 0.4, feet_command())
    assert not e.blocked.any()
    assert np.abs(e.joint_angles()[:3] - kinematics.standing_joints()[:3]).max() < 0.03


def test_a_swing_leg_still_on_the_ground_is_not_blocked():
    e = engine()
    swing = [SWING] + [STANCE] * 5
    run(e, 0.3, feet_command({}, swing))  # switch closed all along: no closing edge
    assert not e.blocked.any()


def test_watchdog_holds_the_pose_when_commands_stop():
    e = engine(watchdog_s=0.06)
    assert e.watchdog_tripped  # nothing received yet
    for k in range(25):  # leg 0 rising: a moving target
        e.apply(feet_command({0: 0.0004 * k}))
        e.step()
    assert not e.watchdog_tripped
    e.apply(feet_command({0: 0.03}))  # a far target (0.5 rad away), then silence
    run(e, 0.06)
    assert e.watchdog_tripped and e.joint_state_msg().watchdog_tripped
    held = e.joint_angles()
    run(e, 0.3)
    settled = e.joint_angles()
    band = HS645MG.saturation_error + HS645MG.deadband_rad
    assert np.abs(settled - held).max() < band + 0.01  # stops where it is
    body = e.body_pose()
    run(e, 1.0)
    assert np.abs(e.joint_angles() - settled).max() < 0.01  # and stays: no sagging
    assert np.abs(e.body_pose()[:3] - body[:3]).max() < 0.001
    far = np.asarray(feet_command({0: 0.03}).position[:3])
    assert np.abs(e.joint_angles()[:3] - far).max() > 0.05  # it never got there
    e.apply(feet_command())
    assert not e.watchdog_tripped


@pytest.mark.parametrize(
    "mutate,why",
    [
        (lambda c: c.position.__setitem__(4, float("nan")), "not finite"),
        (lambda c: c.position.__setitem__(2, 3.0), "outside the servo range"),
        (lambda c: c.position.pop(), "expected 18"),
        (lambda c: c.mode.extend([7, 0, 0, 0, 0, 0]), "unknown leg mode"),
        (lambda c: c.mode.extend([0, 0]), "expected 6"),
    ],
)
def test_invalid_commands_are_rejected_and_never_applied(mutate, why):
    e = engine()
    before = e.servos.commanded.copy()
    bad = feet_command({0: 0.03})
    mutate(bad)
    reason = e.apply(bad)
    assert reason is not None and why in reason
    assert e.commands_rejected == 1 and e.commands_applied == 0
    assert np.array_equal(e.servos.commanded, before)
    e.step()
    assert e.joint_state_msg(rejected_elsewhere=2).commands_rejected == 3


def test_hold_and_relax():
    e = engine()
    run(e, 0.3, feet_command({0: 0.02}))
    e.apply(JointCommand(hold=True))
    assert np.allclose(e.servos.commanded, e.joint_angles())
    z0 = e.body_pose()[2]
    e.apply(JointCommand(relax=True))
    run(e, 0.5)
    assert e.body_pose()[2] < z0 - 0.01  # no torque: the body sinks onto its legs
    assert e.supply_current() == pytest.approx(HS645MG.board_current + 18 * 0.009)


def test_servo_law_deadband_saturation_and_speed():
    bank = ServoBank(HS645MG, n=3)
    bank.set_all(np.zeros(3))
    out = np.zeros(3)
    db = HS645MG.deadband_rad
    bank.drive(np.array([0.5 * db, -3.0, 3.0]), out)
    assert out[0] == 0.0 and out[1] == pytest.approx(0.9) and out[2] == pytest.approx(-0.9)
    bank.drive(np.array([-(db + 0.01), 0.0, 0.0]), out)
    assert out[0] == pytest.approx(HS645MG.kp * 0.01)
    # A coxa in the air swings at about the no-load speed (5 rad/s), not faster.
    e = engine()
    run(e, 0.5, feet_command({0: 0.03}))
    target = feet_command({0: 0.03})
    target.position[0] = kinematics.JOINT_LIMITS[0, 0] + 0.1
    peak = 0.0
    for _ in range(15):
        e.apply(target)
        e.step()
        peak = max(peak, abs(e._velocity[0]))
    assert 3.5 < peak <= 5.2, peak


def test_potentiometers_are_10_bit():
    e = engine(sensors=SensorParams(noise=False))
    run(e, 0.1)
    meas = np.asarray(e.joint_state_msg().position)
    lim = kinematics.JOINT_LIMITS_18
    lsb = (lim[:, 1] - lim[:, 0]) / 1023
    counts = (meas - lim[:, 0]) / lsb
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert np.abs(meas - e.joint_angles()).max() <= lsb.max() / 2 + 1e-12


def test_walk_goes_forward_and_draws_paper_like_current():
    e = engine()
    standing = []
    for _ in range(25):
        e.step()
        standing.append(e.supply_current())
    walking = []
    x0 = e.body_pose()[0]
    for _ in range(200):
        e.apply(tripod_command(e.time, vx=0.08))
        e.step()
        walking.append(e.supply_current())
    dist = e.body_pose()[0] - x0
    assert 0.2 < dist < 0.4, dist  # ~0.08 m/s for 4 s (with the ramp-up)
    assert 1.0 < np.mean(standing) < 4.0
    assert 4.0 < np.mean(walking[50:]) < 10.0  # the paper measured 6.3 A walking
    assert len(e.joint_state_msg().effort) == 18


def test_same_commands_same_trajectory():
    poses = []
    for _ in range(2):
        e = engine()
        for _ in range(50):
            e.apply(tripod_command(e.time, vx=0.08))
            e.step()
        poses.append(e.body_pose())
    assert np.array_equal(poses[0], poses[1])


def test_bench_runs_and_reports_the_figures(capsys):
    import json
    import runpy
    from pathlib import Path

    bench = runpy.run_path(str(Path(__file__).resolve().parent.parent / "bench" / "bench_sim.py"))
    assert bench["main"](["--seconds", "0.5", "--repeat", "1", "--no-io", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rtf_bare_mj_step"] > 0 and out["rtf_physics"] > 0 and out["bare_same_walk"]
    assert 1.0 < out["supply_current_standing_a"] < out["supply_current_walking_a"]


@pytest.mark.slow
def test_bench_with_io_runs_both_process_layouts(capsys):
    import json
    import runpy
    from pathlib import Path

    bench = runpy.run_path(str(Path(__file__).resolve().parent.parent / "bench" / "bench_sim.py"))
    assert bench["main"](["--seconds", "1.0", "--repeat", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for name in ("rtf_service", "rtf_service_in_process", "rtf_lockstep"):
        assert out[name] > 0, name
        # Unpaced real time outruns the answers' round trip: they come a few ticks late,
        # some after the end.
        assert out[f"{name}_commands_applied"] > 0, name  # answered over Zenoh
        assert out[f"{name}_messages_received"] >= 5 * 50, name
        assert out[f"{name}_io_us_per_tick"] > 0, name
    # Lockstep waits for every answer: every tick's command is applied, none is stale.
    assert out["rtf_lockstep_commands_applied"] == 50 and out["rtf_lockstep_stale"] == 0
    assert {"io_cost_vs_bare", "service_slowdown_vs_bare", "goal_io_30pct"} <= out.keys()


def test_camera_in_lockstep_renders_every_frame_offered():
    import threading

    from ragno.twin.sensors import Camera

    e = engine()
    got, lock = [], threading.Lock()

    def on_frame(jpeg: bytes, t: float) -> None:
        with lock:
            got.append(t)

    cam = Camera(e.m, 64, 48, 80, on_frame)
    try:
        for k in range(20):  # far faster than it renders: it must wait
            cam.offer(e.d.qpos, 0.1 * k, wait=True)
        cam.offer(e.d.qpos, 2.0, wait=True)  # the last one waits for the 20th to be taken
        import time

        end = time.monotonic() + 10
        while time.monotonic() < end and len(got) < 21:
            time.sleep(0.01)
    finally:
        cam.close()
    assert cam.error is None, cam.error  # make test installs Mesa's EGL
    assert cam.dropped == 0 and got == [0.1 * k for k in range(20)] + [2.0]


def test_the_camera_has_started_before_the_physics_steps():
    """Its start (OpenCV's import, the GL context, a first frame) holds the GIL for long
    stretches: done inside the constructor, so before the physics loop runs, and the
    warm-up frame is not sent."""
    import sys
    import threading

    from ragno.twin.sensors import Camera

    e = engine()
    got = threading.Event()
    cam = Camera(e.m, 64, 48, 80, lambda jpeg, t: got.set())
    try:
        assert cam._ready.is_set() and "cv2" in sys.modules
        assert cam.error is None, cam.error
        assert cam.frames == 0 and not got.is_set()  # the warm-up is not a frame
        cam.offer(e.d.qpos, 0.0)
        assert got.wait(10) and cam.frames == 1
    finally:
        cam.close()


def test_realtime_factor_zero_runs_unpaced():
    """--realtime-factor 0 (the range sim and hil share): real time as fast as it goes."""
    from ragno.services.sim.loop import SimLoop
    from ragno.services.sim.settings import SimSettings

    class Port:
        stopping = gait_alive = False

        def __init__(self):
            self.ticks, self.slept = 0, 0.0

        def publish(self, vec) -> None:
            self.ticks += 1

        def commands(self) -> list:
            return []

        def sleep(self, seconds: float) -> None:
            self.slept += seconds

        def stats(self, figures: dict) -> None:
            pass

    port = Port()
    cfg = SimSettings(realtime_factor=0.0, duration=1.0)
    SimLoop(engine(), cfg, port).run()
    assert port.ticks == 51 and port.slept == 0.0  # ticks 1..50 and the final state


@pytest.mark.parametrize("lockstep", [True, False])
def test_the_loop_publishes_its_first_tick_once_the_substep_loop_is_loaded(lockstep):
    """Loading the compiled substep loop holds the GIL: the first tick (in lockstep the
    first clock, from which a run's real-time factor counts) waits until it is in."""
    import threading
    import time

    from ragno.services.sim.loop import SimLoop
    from ragno.services.sim.settings import SimSettings

    done = threading.Event()

    class Port:
        stopping = gait_alive = False

        def __init__(self):
            self.loaded_at_first = None
            self.ticks = 0

        def publish(self, vec) -> None:
            if self.loaded_at_first is None:
                self.loaded_at_first = done.is_set()
            self.ticks += 1

        def commands(self) -> list:
            return []

        def wait_command(self, timeout: float):
            return JointCommand(hold=True, tick=self.ticks)

        def sleep(self, seconds: float) -> None:
            pass

        def stats(self, figures: dict) -> None:
            pass

    def load():
        time.sleep(0.3)
        done.set()

    port = Port()
    cfg = SimSettings(lockstep=lockstep, realtime_factor=0.0, duration=0.1)
    loop = SimLoop(engine(), cfg, port)
    loop.loading = threading.Thread(target=load, daemon=True)
    loop.loading.start()
    loop.run()
    assert port.loaded_at_first is True and loop.loading is None
    assert port.ticks == 6  # ticks 1..5 and the final state
