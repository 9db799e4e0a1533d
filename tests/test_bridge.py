"""The bridge service over real Zenoh and a real pty: `ragno bridge` and the virtual robot."""

from __future__ import annotations

import math
import subprocess
import threading
import time

import numpy as np
import pytest
from conftest import RAGNO, wait_until
from virtual_robot import VirtualRobot

from ragno.link import protocol as sp
from ragno.msgs import Health, JointCommand, LegMode, keys
from ragno.robot import kinematics
from ragno.runtime import codec

FAST = [
    "--timeout-ms",
    "60",
    "--silent-after",
    "3",
    "--reconnect-min-s",
    "0.05",
    "--reconnect-max-s",
    "0.3",
    "--config-retry-s",
    "0.3",
]


class Listener:
    """Everything the bridge publishes, decoded (a failing decode fails the test)."""

    def __init__(self, zsession, robot: str):
        self.lock = threading.Lock()
        self.msgs: dict[str, list] = {"joints": [], "contacts": [], "imu": [], "health": []}
        self.errors: list[str] = []
        self._subs = [
            zsession.declare_subscriber(
                spec.expr(robot, "bridge" if spec.per_service else None), self._cb(name, spec)
            )
            for name, spec in (
                ("joints", keys.STATE_JOINTS),
                ("contacts", keys.STATE_CONTACTS),
                ("imu", keys.STATE_IMU),
                ("health", keys.HEALTH),
            )
        ]

    def _cb(self, name, spec):
        def on_sample(sample):
            try:
                msg = codec.decode(spec, sample.payload.to_bytes())
            except codec.MessageError as exc:
                self.errors.append(str(exc))
                return
            with self.lock:
                self.msgs[name].append((time.monotonic(), msg))

        return on_sample

    def count(self, name: str) -> int:
        with self.lock:
            return len(self.msgs[name])

    def last(self, name: str):
        with self.lock:
            return self.msgs[name][-1][1] if self.msgs[name] else None

    def since(self, name: str, t: float) -> list:
        with self.lock:
            return [m for ts, m in self.msgs[name] if ts >= t]

    def health(self, pred, timeout: float = 5.0, since: float = 0.0):
        """Wait for a health message (received after `since`) that satisfies pred."""
        found = []

        def check():
            with self.lock:
                found[:] = [m for t, m in self.msgs["health"] if t >= since and pred(m)]
            return bool(found)

        return found[-1] if wait_until(check, timeout) else None

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


@pytest.fixture
def robot(tmp_path):
    r = VirtualRobot(tmp_path / "robot.tty").start()
    yield r
    r.stop()


@pytest.fixture
def listen(zsession, robot_name):
    lis = Listener(zsession, robot_name)
    yield lis
    lis.close()
    assert not lis.errors, lis.errors


def start_bridge(start_service, robot, listen, *extra: str, wait_state: bool = True):
    svc = start_service("bridge", "--device", str(robot.link), *FAST, *extra)
    if wait_state:
        assert wait_until(lambda: listen.count("joints") > 0, 15), svc.output()
    return svc


def put_cmd(zsession, robot_name, cmd: JointCommand, seq: int = 1, raw: bool = False) -> None:
    cmd.header.seq = seq
    cmd.header.stamp.FromNanoseconds(int(time.time() * 1e9))
    data = cmd.SerializeToString() if raw else codec.encode(cmd)
    zsession.put(keys.CMD_JOINTS.expr(robot_name), data)


def test_state_at_rate_config_handshake_and_imu(start_service, robot, listen):
    robot.roll, robot.pitch = 0.10, -0.05
    svc = start_bridge(start_service, robot, listen)
    # Push, then read back, on connect (after the version check).
    names = [type(f).__name__ for f in robot.orders() if not isinstance(f, sp.StateRequest)]
    assert names[:3] == ["Version", "Config", "ConfigRead"], names
    cfg = robot.orders(sp.Config)[0]
    assert cfg.watchdog_ms == 250 and cfg.min_us == (900,) * 18 and cfg.max_us == (2100,) * 18
    # The contract at the poll rate: 50 Hz for each of the three keys.
    time.sleep(0.3)
    t0 = time.monotonic()
    time.sleep(1.0)
    for name in ("joints", "contacts", "imu"):
        n = len(listen.since(name, t0))
        assert 40 <= n <= 60, (name, n, svc.output())
    js = listen.last("joints")
    assert len(js.position) == 18 and len(js.blocked) == 6 and len(js.velocity) == 18
    assert np.allclose(
        js.position, kinematics.pulses_us_to_angles(np.full(18, 1500.0)), atol=0.003
    )  # the virtual servos sit at 1500 us until commanded
    assert len(listen.last("contacts").contact) == 6
    imu = listen.last("imu")
    assert imu.roll == pytest.approx(0.10, abs=0.01) and imu.pitch == pytest.approx(-0.05, abs=0.01)
    assert imu.accel_x == pytest.approx(9.81 * math.sin(0.05), abs=0.1)
    assert imu.gyro_z == pytest.approx(0.0, abs=0.01)
    h = listen.health(lambda m: m.state == Health.STATE_OK and "rtt_ms_p50" in m.stats)
    assert h is not None, svc.output()
    for stat in (
        "fps",
        "crc_errors",
        "garbage_bytes",
        "timeouts",
        "rtt_ms_p50",
        "rtt_ms_p99",
        "reconnects",
    ):
        assert stat in h.stats
    assert 40 <= h.stats["fps"] <= 70 and h.stats["rtt_ms_p50"] < 20
    assert svc.terminate()[0] == 0
    assert isinstance(robot.orders()[-1], sp.Hold)  # leaves the robot holding still


def test_command_becomes_pulse_widths(start_service, robot, listen, zsession, robot_name):
    start_bridge(start_service, robot, listen)
    q = kinematics.standing_joints()
    q18 = np.asarray(q, float).reshape(18)
    q18[0] = kinematics.JOINT_LIMITS[0, 1]  # at the limit: still sent, not beyond
    modes = [LegMode.LEG_MODE_SWING, 0, 0, LegMode.LEG_MODE_RELEASE, 0, 0]
    put_cmd(zsession, robot_name, JointCommand(position=q18.tolist(), mode=modes), seq=7)
    assert wait_until(lambda: robot.orders(sp.SetRefs), 5)
    refs = robot.orders(sp.SetRefs)[-1]
    assert list(refs.pulses_us) == [int(v) for v in np.rint(kinematics.angles_to_pulses_us(q18))]
    assert refs.pulses_us[0] == 2100
    assert [int(m) for m in refs.modes] == [1, 0, 0, 2, 0, 0]
    # The servos follow; the pots bring the angles back within a count (0.13 deg).
    assert wait_until(lambda: np.allclose(listen.last("joints").position, q18, atol=0.004), 5)
    js = listen.last("joints")
    assert js.command_seq == 7 and not js.watchdog_tripped
    put_cmd(zsession, robot_name, JointCommand(hold=True), seq=8)
    assert wait_until(lambda: robot.orders(sp.Hold), 5)  # the newest command wins: pace
    put_cmd(zsession, robot_name, JointCommand(relax=True), seq=9)
    assert wait_until(lambda: robot.orders(sp.Relax), 5)
    kinds = [type(f) for f in robot.orders() if isinstance(f, (sp.SetRefs, sp.Hold, sp.Relax))]
    assert kinds[-3:] == [sp.SetRefs, sp.Hold, sp.Relax]
    # No more commands: after watchdog_ms the contract says so.
    put_cmd(zsession, robot_name, JointCommand(position=q18.tolist()), seq=10)
    assert wait_until(lambda: listen.last("joints").watchdog_tripped, 3)


def test_malformed_commands_never_make_a_frame(start_service, robot, listen, zsession, robot_name):
    start_bridge(start_service, robot, listen)
    good = kinematics.standing_joints().reshape(18).tolist()
    bad = [
        JointCommand(position=[math.nan] + good[1:]),
        JointCommand(position=good[:17]),
        JointCommand(position=[5.0] + good[1:]),  # beyond the servo range
        JointCommand(position=good, mode=[7, 0, 0, 0, 0, 0]),  # no such LegMode
        JointCommand(position=good, mode=[0, 0, 0]),
        JointCommand(hold=True, relax=True),
    ]
    for i, cmd in enumerate(bad):
        put_cmd(zsession, robot_name, cmd, seq=i + 1, raw=True)
        time.sleep(0.03)  # the bridge keeps only the newest command: let it see each
    zsession.put(keys.CMD_JOINTS.expr(robot_name), b"\x12\x05garbage")
    time.sleep(0.5)
    assert robot.orders(sp.SetRefs) == [] and robot.orders(sp.Hold) == []
    h = listen.health(lambda m: m.stats.get("commands_rejected", 0) >= len(bad) + 1)
    assert h is not None, [m.stats for _, m in listen.msgs["health"]][-1:]
    assert wait_until(lambda: listen.last("joints").commands_rejected >= len(bad) + 1, 3)
    put_cmd(zsession, robot_name, JointCommand(position=good), seq=99)  # still works
    assert wait_until(lambda: len(robot.orders(sp.SetRefs)) == 1, 5)


def test_foot_switch_in_swing_blocks_the_leg(start_service, robot, listen, zsession, robot_name):
    start_bridge(start_service, robot, listen)
    q = kinematics.standing_joints().reshape(18).tolist()
    swing2 = [0, 0, LegMode.LEG_MODE_SWING, 0, 0, 0]
    put_cmd(zsession, robot_name, JointCommand(position=q, mode=swing2), seq=1)
    assert wait_until(lambda: robot.orders(sp.SetRefs), 5)
    robot.set_foot(4, True)  # stance leg touching: reported, not blocked
    robot.set_foot(2, True)  # swing leg touching: blocked at once
    assert wait_until(
        lambda: list(listen.last("joints").blocked) == [False, False, True, False, False, False], 3
    )
    assert list(listen.last("contacts").contact) == [False, False, True, False, True, False]
    release = [0, 0, LegMode.LEG_MODE_RELEASE, 0, 0, 0]
    put_cmd(zsession, robot_name, JointCommand(position=q, mode=release), seq=2)
    assert wait_until(lambda: not any(listen.last("joints").blocked), 3)
    robot.leg_faults[3] = True  # the master lost its SPI link to leg rf
    h = listen.health(lambda m: m.state == Health.STATE_DEGRADED and "rf" in m.detail, 3)
    assert h is not None and listen.last("joints").error_flags & (1 << (8 + 3))


def test_config_mismatch_refuses_references_until_it_matches(
    start_service, robot, listen, zsession, robot_name
):
    robot.config_override = {"watchdog_ms": 999}
    start_bridge(start_service, robot, listen)
    h = listen.health(lambda m: m.state == Health.STATE_ERROR and "mismatch" in m.detail)
    assert h is not None and "watchdog_ms 999 != 250" in h.detail
    q = kinematics.standing_joints().reshape(18).tolist()
    put_cmd(zsession, robot_name, JointCommand(position=q), seq=1)
    assert listen.health(lambda m: m.stats.get("refs_refused", 0) >= 1) is not None
    assert robot.orders(sp.SetRefs) == []
    assert len(robot.orders(sp.Config)) >= 2  # pushed again every config_retry_s
    robot.config_override = None
    assert (
        listen.health(lambda m: m.state == Health.STATE_OK, 5, since=time.monotonic()) is not None
    )
    put_cmd(zsession, robot_name, JointCommand(position=q), seq=2)
    assert wait_until(lambda: robot.orders(sp.SetRefs), 5)


def test_garbage_on_the_line_is_counted_and_skipped(start_service, robot, listen):
    start_bridge(start_service, robot, listen)
    frame = bytearray(sp.encode(sp.Pong(token=1, seq=3)))
    frame[-1] ^= 0xFF  # a frame with a bad CRC
    for _ in range(20):
        robot.inject(b"\x00\xff\xa5garbage\x5a" + bytes(frame) + bytes(range(40)))
        time.sleep(0.01)
    h = listen.health(
        lambda m: m.stats.get("crc_errors", 0) >= 20 and m.stats.get("garbage_bytes", 0) >= 20 * 50
    )
    assert h is not None, [m.stats for _, m in listen.msgs["health"]][-1:]
    t0 = time.monotonic()
    assert wait_until(lambda: len(listen.since("joints", t0)) >= 20, 3)


def test_silent_robot_degrades_then_recovers(start_service, robot, listen):
    start_bridge(start_service, robot, listen)
    assert listen.health(lambda m: m.state == Health.STATE_OK) is not None
    robot.silent = True
    h = listen.health(lambda m: m.state == Health.STATE_DEGRADED and "silent" in m.detail)
    assert h is not None
    assert listen.health(lambda m: m.stats.get("timeouts", 0) >= 3) is not None
    t0 = time.monotonic()
    time.sleep(1.0)
    assert len(listen.since("health", t0)) <= 3  # once a second, not every poll
    n_cfg = len(robot.orders(sp.Config))
    robot.silent = False
    t0 = time.monotonic()
    assert wait_until(lambda: listen.since("joints", t0), 3)
    assert listen.health(lambda m: m.state == Health.STATE_OK, 3, since=t0) is not None
    assert len(robot.orders(sp.Config)) > n_cfg  # re-checked: it may have rebooted


def test_device_disappears_and_returns(start_service, robot, listen):
    svc = start_bridge(start_service, robot, listen)
    robot.disappear()
    h = listen.health(lambda m: m.state == Health.STATE_ERROR and str(robot.link) in m.detail)
    assert h is not None, svc.output()
    time.sleep(0.5)
    robot.reappear()
    t0 = time.monotonic()
    assert wait_until(lambda: len(listen.since("joints", t0)) >= 5, 5), svc.output()
    h = listen.health(lambda m: m.state == Health.STATE_OK and m.stats.get("reconnects") == 1)
    assert h is not None
    assert "lost" in svc.output() and "connected to" in svc.output()


def test_missing_device_waits_then_connects(start_service, tmp_path, listen):
    path = tmp_path / "later.tty"
    svc = start_service("bridge", "--device", str(path), *FAST)
    h = listen.health(lambda m: m.state == Health.STATE_ERROR and "not found" in m.detail, 10)
    assert h is not None and str(path) in h.detail, svc.output()
    robot = VirtualRobot(path).start()
    try:
        assert wait_until(lambda: listen.count("joints") > 0, 10), svc.output()
        assert f"serial device {path} not found" in svc.output()
    finally:
        robot.stop()


def test_missing_device_with_no_wait_exits_2(tmp_path, service_env):
    path = tmp_path / "absent.tty"
    r = subprocess.run(
        [RAGNO, "bridge", "--device", str(path), "--no-wait"],
        env=service_env,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2
    assert f"serial device {path} not found" in r.stderr


def test_parameters_apply_live(start_service, robot, listen, zsession, robot_name, tmp_path):
    from ragno.cli.params import query

    start_bridge(start_service, robot, listen)
    body = query(zsession, robot_name, "bridge", {"poll_rate_hz": 20}, 3.0)
    assert body["params"]["poll_rate_hz"] == 20
    time.sleep(0.3)
    t0 = time.monotonic()
    time.sleep(1.0)
    assert 15 <= len(listen.since("joints", t0)) <= 25
    with pytest.raises(ValueError, match="does not exist"):
        query(zsession, robot_name, "bridge", {"calibration": str(tmp_path / "none.yaml")}, 3.0)
    cal = tmp_path / "cal.yaml"
    cal.write_text("offsets_us: 10\n")
    n = len(robot.orders(sp.Config))
    query(zsession, robot_name, "bridge", {"calibration": str(cal)}, 3.0)
    assert wait_until(lambda: len(robot.orders(sp.Config)) > n, 3)
    assert robot.orders(sp.Config)[-1].offsets_us == (10,) * 18


def test_watchdog_tripped_is_the_robots_own_flag(
    start_service, robot, listen, zsession, robot_name
):
    """The bridge polls all the time: only servo orders re-arm the robot's watchdog, so it
    trips when commands stop; the bridge reports that flag and no estimate of its own."""
    start_bridge(start_service, robot, listen)
    q18 = kinematics.standing_joints().reshape(18)
    robot.watchdog_enabled = False  # a robot whose watchdog does not trip...
    put_cmd(zsession, robot_name, JointCommand(position=q18.tolist()), seq=1)
    assert wait_until(lambda: robot.orders(sp.SetRefs), 5)
    time.sleep(0.6)  # > watchdog_ms without a command, polled
    js = listen.last("joints")
    assert not js.watchdog_tripped, js  # ...is not reported as tripped
    robot.watchdog_enabled = True  # the rule: polling does not re-arm it
    assert wait_until(lambda: listen.last("joints").watchdog_tripped, 3)
    js = listen.last("joints")
    assert js.error_flags >> 16 & int(sp.Status.WATCHDOG), hex(js.error_flags)
    put_cmd(zsession, robot_name, JointCommand(position=q18.tolist()), seq=2)
    assert wait_until(lambda: not listen.last("joints").watchdog_tripped, 3)


def test_state_requests_in_flight_are_bounded(start_service, robot, listen):
    """A slow link: replies come 200 ms late. Polling at 50 Hz with a 1 s timeout would
    pile up ten requests (and overflow the master's transmit ring); at most
    max_in_flight (2) are out at once, and the measurements keep coming."""
    robot.reply_delay_s = 0.2
    start_bridge(start_service, robot, listen, "--timeout-ms", "1000")
    robot.max_requests_outstanding = 0
    t0 = time.monotonic()
    time.sleep(1.5)
    assert robot.max_requests_outstanding <= 2, robot.max_requests_outstanding
    assert len(listen.since("joints", t0)) >= 5
