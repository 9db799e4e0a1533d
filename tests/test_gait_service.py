"""The gait service over real Zenoh: control rate, lockstep ticks, holding, params, commands."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from conftest import wait_until

from ragno.cli.params import alive, query
from ragno.config import ConfigError
from ragno.msgs import (
    Clock,
    FootContacts,
    GaitCommand,
    GaitType,
    Imu,
    JointState,
    LegMode,
    VelocityCommand,
    keys,
)
from ragno.robot import kinematics
from ragno.runtime import codec

Q0 = kinematics.standing_joints().tolist()


def _stamped(msg, t: float):
    msg.header.stamp.FromNanoseconds(int(round(t * 1e9)))
    msg.header.seq = 1
    return codec.encode(msg)


class Probe:
    """The test's side of the bus: fake robot state in, the service's outputs recorded."""

    def __init__(self, session, robot: str):
        self.s, self.robot = session, robot
        self.cmds: list = []
        self.phases: list = []
        self.lock = threading.Lock()
        self.subs = [
            session.declare_subscriber(
                keys.CMD_JOINTS.expr(robot), self._on(self.cmds, keys.CMD_JOINTS)
            ),
            session.declare_subscriber(
                keys.GAIT_PHASE.expr(robot), self._on(self.phases, keys.GAIT_PHASE)
            ),
        ]

    def _on(self, store, spec):
        def cb(sample):
            m = codec.decode(spec, sample.payload.to_bytes())
            with self.lock:
                store.append((time.monotonic(), m))

        return cb

    def put(self, spec, msg, t: float = 0.0) -> None:
        self.s.put(spec.expr(self.robot), _stamped(msg, t))

    def state(self, t: float = 0.0) -> None:
        self.put(keys.STATE_JOINTS, JointState(position=Q0, blocked=[False] * 6), t)
        self.put(keys.STATE_CONTACTS, FootContacts(contact=[True] * 6), t)
        self.put(keys.STATE_IMU, Imu(), t)

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()


@pytest.fixture
def probe(zsession, robot_name):
    p = Probe(zsession, robot_name)
    yield p
    p.close()


# s: a lockstep gait announces itself and ticks once its compiled kernels are loaded
# (seconds on a loaded host; the service's KERNELS_WAIT is 10 s)
FIRST_TICK = 15


def _wait_alive(zsession, robot_name, svc) -> None:
    assert wait_until(lambda: "gait" in alive(zsession, robot_name, 0.5), 15), svc.output()


def _feed(probe, stop: threading.Event, rate: float = 50.0) -> threading.Thread:
    def loop():
        while not stop.is_set():
            probe.state(time.time())
            time.sleep(1.0 / rate)

    th = threading.Thread(target=loop, daemon=True)
    th.start()
    return th


def test_real_time_rate_walking_and_holding_when_state_stops(
    start_service, zsession, robot_name, probe
):
    svc = start_service("gait", "--rate-hz", "50", "--state-timeout", "0.3")
    _wait_alive(zsession, robot_name, svc)
    stop = threading.Event()
    feeder = _feed(probe, stop)
    try:
        assert wait_until(lambda: len(probe.cmds) > 10, 5), svc.output()
        n0 = len(probe.cmds)
        time.sleep(2.0)
        stamps = np.array([m.header.stamp.ToNanoseconds() * 1e-9 for _, m in probe.cmds[n0:]])
        period = np.median(np.diff(stamps))
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
        # 50 Hz on the service's clock; a loaded test machine may cost it a tick now and then
        assert period == pytest.approx(0.02, abs=0.002) and rate >= 40, f"{rate:.1f} Hz"
        cmd = probe.cmds[-1][1]
        assert len(cmd.position) == 18 and len(cmd.mode) == 6 and cmd.tick == 0
        np.testing.assert_allclose(cmd.position, Q0, atol=1e-6)  # standing, no jump
        for _ in range(5):
            probe.put(keys.CMD_VELOCITY, VelocityCommand(vx=0.1))
        assert wait_until(lambda: any(lp.swing for lp in probe.phases[-1][1].legs), 3)
        # swing legs go out as SWING (late enough in the swing), so the reflex works
        assert wait_until(lambda: LegMode.LEG_MODE_SWING in probe.cmds[-1][1].mode, 3)
        assert len(probe.phases[-1][1].legs) == 6
    finally:
        stop.set()
        feeder.join()
    # joint state stopped: within the timeout and a landing, all feet down and still
    time.sleep(0.3 + 0.5)
    with probe.lock:
        recent = [m for t, m in probe.cmds if t > time.monotonic() - 0.3]
        phase = probe.phases[-1][1]
    assert len(recent) >= 10
    assert not any(lp.swing for lp in phase.legs), svc.output()
    assert phase.stability_margin > 0.01
    ref = np.asarray(recent[0].position)
    assert all(np.allclose(m.position, ref, atol=1e-9) for m in recent)
    assert "no joint state" in svc.output()


def test_lockstep_answers_each_clock_tick_once(start_service, zsession, robot_name, probe):
    svc = start_service("gait", "--lockstep")
    _wait_alive(zsession, robot_name, svc)
    probe.put(keys.CMD_VELOCITY, VelocityCommand(vx=0.12), t=0.2)  # held until t = 0.2
    time.sleep(0.2)
    positions = []
    for k in range(1, 41):
        t = (k - 1) * 0.02
        probe.state(t)
        probe.put(keys.SIM_CLOCK, Clock(tick=k, sim_time=t, lockstep=True), t)
        wait = FIRST_TICK if k == 1 else 3
        assert wait_until(lambda k=k: any(m.tick == k for _, m in probe.cmds), wait), (
            f"no answer to tick {k}\n{svc.output()}"
        )
        positions.append(next(m.position for _, m in probe.cmds if m.tick == k))
    time.sleep(0.3)  # no extra, no wall-clock commands
    ticks = [m.tick for _, m in probe.cmds]
    assert ticks == list(range(1, 41))
    stamps = [m.header.stamp.ToNanoseconds() * 1e-9 for _, m in probe.cmds]
    np.testing.assert_allclose(stamps, np.arange(40) * 0.02, atol=1e-6)
    # the velocity held for t = 0.2 started the walk exactly at tick 11
    moved = [i for i, p in enumerate(positions) if not np.allclose(p, Q0, atol=1e-9)]
    assert moved and moved[0] == 10
    # a resent tick gets the same answer again, the engine does not step
    probe.put(keys.SIM_CLOCK, Clock(tick=40, sim_time=0.78, lockstep=True), 0.78)
    assert wait_until(lambda: len(probe.cmds) == 41, 3)
    assert probe.cmds[-1][1].position == probe.cmds[-2][1].position


def test_lockstep_tick_waits_for_its_switches_and_imu(start_service, zsession, robot_name, probe):
    """A lockstep tick is stepped on the tick's whole state: a first tick whose switches and
    IMU are still on their way (or lost while the links came up, then resent) waits for
    them rather than stepping on the joints alone, which another run would not."""
    svc = start_service("gait", "--lockstep")
    _wait_alive(zsession, robot_name, svc)
    probe.put(keys.STATE_JOINTS, JointState(position=Q0, blocked=[False] * 6), 0.0)
    probe.put(keys.SIM_CLOCK, Clock(tick=1, sim_time=0.0, lockstep=True), 0.0)
    time.sleep(0.4)
    assert not probe.cmds, "answered tick 1 on the joints alone"
    probe.put(keys.STATE_CONTACTS, FootContacts(contact=[True] * 6), 0.0)
    time.sleep(0.2)
    assert not probe.cmds, "answered tick 1 without its IMU"
    probe.put(keys.STATE_IMU, Imu(), 0.0)
    assert wait_until(lambda: any(m.tick == 1 for _, m in probe.cmds), FIRST_TICK), svc.output()
    assert "answering on older state" not in svc.output()


def test_lockstep_tick_waits_for_the_commands_its_clock_counts(
    start_service, zsession, robot_name, probe
):
    """A command can come after the clock of the tick it is due at (it travels on its own
    path): the tick waits until as many commands have arrived as its clock counts, and a
    command due at the tick acts at it, however late it came."""
    svc = start_service("gait", "--lockstep")
    _wait_alive(zsession, robot_name, svc)
    probe.state(0.0)
    probe.put(keys.SIM_CLOCK, Clock(tick=1, sim_time=0.0, lockstep=True, inputs=1), 0.0)
    time.sleep(0.4)
    assert not probe.cmds, "stepped before the command its clock counts"
    probe.put(keys.CMD_VELOCITY, VelocityCommand(vx=0.12), t=0.02)
    assert wait_until(lambda: any(m.tick == 1 for _, m in probe.cmds), FIRST_TICK), svc.output()
    for k in (2, 3):  # counted once: no more waiting; the velocity acts at its tick, 2
        t = (k - 1) * 0.02
        probe.state(t)
        probe.put(keys.SIM_CLOCK, Clock(tick=k, sim_time=t, lockstep=True, inputs=1), t)
        assert wait_until(lambda k=k: any(m.tick == k for _, m in probe.cmds), 1), svc.output()
    assert "did not arrive" not in svc.output()
    pos = {m.tick: m.position for _, m in probe.cmds}
    assert np.allclose(pos[1], Q0, atol=1e-9) and not np.allclose(pos[2], Q0, atol=1e-9)


def test_params_set_and_rejected(start_service, zsession, robot_name):
    svc = start_service("gait")
    _wait_alive(zsession, robot_name, svc)
    got = query(zsession, robot_name, "gait", None, 5)["params"]
    assert got["gait"] == "tripod" and got["rate_hz"] >= 50
    got = query(zsession, robot_name, "gait", {"step_height": 0.02, "tripod_period": 0.9}, 5)[
        "params"
    ]
    assert got["step_height"] == 0.02 and got["tripod_period"] == 0.9
    for bad, word in [
        ({"tripod_duty": 0.3}, "tripod_duty"),
        ({"body_height": 0.2}, "maximum"),
        ({"sit_height": 0.03}, "sit_height"),
        ({"gallop": 1}, "unknown key"),
        ({"gait": "canter"}, "not one of"),
    ]:
        with pytest.raises(ConfigError, match=word):
            query(zsession, robot_name, "gait", bad, 5)
    assert query(zsession, robot_name, "gait", None, 5)["params"]["step_height"] == 0.02


def test_gait_command_switches_and_rejects(start_service, zsession, robot_name, probe):
    svc = start_service("gait")
    _wait_alive(zsession, robot_name, svc)
    stop = threading.Event()
    feeder = _feed(probe, stop)
    try:
        assert wait_until(lambda: len(probe.phases) > 5, 5), svc.output()
        cmd = GaitCommand(gait=GaitType.GAIT_WAVE)
        cmd.params.step_height = 0.02
        probe.put(keys.CMD_GAIT, cmd)
        assert wait_until(lambda: probe.phases[-1][1].gait == GaitType.GAIT_WAVE, 3)
        assert query(zsession, robot_name, "gait", None, 5)["params"]["gait"] == "wave"
        bad = GaitCommand(gait=GaitType.GAIT_TRIPOD)
        bad.params.duty_factor = 0.2  # fewer than three feet down
        probe.put(keys.CMD_GAIT, bad)
        assert wait_until(lambda: "rejected a gait command" in svc.output(), 3)
        time.sleep(0.2)
        assert probe.phases[-1][1].gait == GaitType.GAIT_WAVE
    finally:
        stop.set()
        feeder.join()


def test_a_clamp_that_moves_between_legs_is_logged_once_per_period(caplog):
    from types import SimpleNamespace

    from ragno.services.gait.outputs import CLAMP_LOG_PERIOD, TickLog, clamp_kind

    stride = "stride: leg {} would travel 0.105 m > stride 0.090 m"
    assert clamp_kind(stride.format("lf")) == clamp_kind(stride.format("lr"))
    assert clamp_kind(stride.format("lf")) != clamp_kind("reach: leg lf cannot reach (1, 2, 3) m")
    engine = SimpleNamespace(limit=SimpleNamespace(twist=(0.03, 0.0, 0.0)), name="wave")
    log = TickLog(engine)
    ticks = [(0.02 * k, stride.format("lf" if k % 2 else "lr")) for k in range(300)]
    ticks.append((6.02, "reach: leg rr cannot reach (-0.23, -0.11, -0.05) m (beyond reach)"))
    with caplog.at_level("WARNING"):
        for t, reason in ticks:
            out = SimpleNamespace(events=[], mode="walking", gait=engine, clamp_reason=reason)
            log.tick(out, t)
    lines = [r.getMessage() for r in caplog.records if "clamped" in r.getMessage()]
    # the alternating stride clamp at 0 s and again once the period is over; the new kind
    assert len(lines) == 2 + 1 and CLAMP_LOG_PERIOD < 6.0, lines
    assert "reach: leg rr" in lines[-1]
