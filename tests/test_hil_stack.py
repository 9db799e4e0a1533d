"""HIL on the whole stack: the gait walks the robot through bridge -> pty -> firmware -> sim."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import wait_until
from hil_walk import run_walk
from ragno.services.hil import harness as hh

from ragno.link import protocol as sp
from ragno.msgs import Health, VelocityCommand, keys
from ragno.runtime import codec

pytestmark = [pytest.mark.slow, pytest.mark.skipif(bool(hh.tools_missing()), reason=hh.SKIP_REASON)]


@pytest.fixture(scope="module")
def built():
    hh.build()


def test_tripod_walk_in_hil_moves_like_the_sim(built, hil_walk, tmp_path):
    results = {"sim": run_walk(tmp_path, "sim", timeout=150), "hil": hil_walk}
    sim, hil = results["sim"], results["hil"]
    assert not sim["fell"] and not hil["fell"], (sim, hil)
    d_sim, d_hil = sim["displacement_m"], hil["displacement_m"]
    assert d_sim > 0.2, sim
    assert abs(d_hil - d_sim) <= 0.3 * d_sim, (d_sim, d_hil, hil)
    fs, fh = sim["final_pose"], hil["final_pose"]
    heading_sim = math.atan2(fs["y"], fs["x"])
    heading_hil = math.atan2(fh["y"], fh["x"])
    assert abs(heading_hil - heading_sim) < math.radians(10), (fs, fh)


class Poses:
    """truth/pose and state/joints as they arrive."""

    def __init__(self, zsession, robot: str):
        self.lock = threading.Lock()
        self.poses: list[tuple[float, object]] = []
        self.joints: list = []
        self.joint_t: list[float] = []
        self._subs = [
            zsession.declare_subscriber(keys.TRUTH_POSE.expr(robot), self._pose),
            zsession.declare_subscriber(keys.STATE_JOINTS.expr(robot), self._joint),
        ]

    def _pose(self, sample) -> None:
        m = codec.decode(keys.TRUTH_POSE, sample.payload.to_bytes())
        with self.lock:
            self.poses.append((time.monotonic(), m))

    def _joint(self, sample) -> None:
        m = codec.decode(keys.STATE_JOINTS, sample.payload.to_bytes())
        with self.lock:
            self.joints.append(m)
            self.joint_t.append(time.monotonic())

    def last(self):
        with self.lock:
            return self.poses[-1][1] if self.poses else None

    def since(self, t: float) -> list:
        with self.lock:
            return [m for ts, m in self.poses if ts >= t]

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


def test_killing_the_gait_service_makes_the_firmware_watchdog_hold_the_stance(
    built, start_service, zsession, robot_name
):
    poses = Poses(zsession, robot_name)
    try:
        hil = start_service("hil", "--no-build", "--realtime-factor", "1")
        gait = start_service("gait")
        assert wait_until(lambda: len(poses.joints) > 10 and poses.last() is not None, 30), (
            hil.output()[-3000:] + gait.output()[-2000:]
        )
        vel = zsession.declare_publisher(keys.CMD_VELOCITY.expr(robot_name))
        start = poses.last()
        t_end = time.monotonic() + 3.0
        seq = 0
        while time.monotonic() < t_end:
            seq += 1
            cmd = VelocityCommand(vx=0.12)
            cmd.header.seq = seq
            cmd.header.stamp.FromNanoseconds(time.time_ns())
            vel.put(codec.encode(cmd))
            time.sleep(0.1)
        moved = poses.last()
        assert moved.x - start.x > 0.05, (start, moved, gait.output()[-2000:])
        with poses.lock:
            assert not any(j.watchdog_tripped for j in poses.joints[-10:])
        t_kill = time.monotonic()
        gait.close()  # SIGKILL: no last command, no goodbye
        time.sleep(1.0)  # the watchdog (250 ms) and the motion settle
        t0 = time.monotonic()
        time.sleep(1.5)
        held = poses.since(t0)
        assert len(held) > 20, hil.output()[-3000:]
        x = np.array([p.x for p in held])
        z = np.array([p.z for p in held])
        assert np.ptp(x) < 0.01, x  # standing still...
        assert z.min() > 0.045, z  # ...on its legs, not on its belly
        assert abs(held[-1].roll) < 0.2 and abs(held[-1].pitch) < 0.2
        with poses.lock:
            js = poses.joints[-1]
            trips = [
                t
                for t, j in zip(poses.joint_t, poses.joints, strict=True)
                if t >= t_kill and j.watchdog_tripped
            ]
        # (a leg the gait left in swing may be blocked by its reflex: it holds too)
        # The firmware's own watchdog tripped although the bridge kept polling (only
        # servo orders re-arm it); the bridge maps its WATCHDOG status, nothing else.
        assert js.watchdog_tripped, js
        assert js.error_flags >> 16 & int(sp.Status.WATCHDOG), hex(js.error_flags)
        trip_s = trips[0] - t_kill
        print(f"watchdog reported {1000 * trip_s:.0f} ms after the gait was killed")
        # 250 ms after the last order the firmware got, which can be up to ~3 control
        # periods older than the kill (the gait answers each state as it comes, the
        # bridge polls at 50 Hz, the harness paces firmware time only roughly to the
        # wall clock); on the late side the pending ticks and the poll.
        assert 0.15 < trip_s < 0.8, trip_s
        assert "firmware halted" not in hil.output()
        # A clean stop: the bridge's goodbye, the harness, the run folder.
        rc, took = hil.terminate(timeout=10)
        assert rc == 0 and took < 3.0, (rc, took, hil.output()[-2000:])
        assert not Path(f"/tmp/ragno-hil-{robot_name}").exists()
    finally:
        poses.close()


def test_state_is_stamped_on_the_harness_clock_as_sim_clock_is(
    built, start_service, zsession, robot_name
):
    """One clock in a hil run (docs/design.md §6): the child bridge stamps state/* on
    sim/clock (`--clock sim`), within a control period or two of the clock it follows."""
    from ragno.msgs.stamps import stamp_s

    seen, lock = [], threading.Lock()
    latest = {"clock": None}

    def on_clock(sample):
        m = codec.decode(keys.SIM_CLOCK, sample.payload.to_bytes())
        with lock:
            latest["clock"] = m.sim_time

    def on_joint(sample):
        m = codec.decode(keys.STATE_JOINTS, sample.payload.to_bytes())
        with lock:
            if latest["clock"] is not None:
                seen.append((stamp_s(m), latest["clock"]))

    subs = [
        zsession.declare_subscriber(keys.SIM_CLOCK.expr(robot_name), on_clock),
        zsession.declare_subscriber(keys.STATE_JOINTS.expr(robot_name), on_joint),
    ]
    try:
        hil = start_service("hil", "--no-build", "--realtime-factor", "1")
        assert wait_until(lambda: len(seen) > 20, 40), hil.output()[-3000:]
    finally:
        for s in subs:
            s.undeclare()
    with lock:
        pairs = np.array(seen)
    stamps, clocks = pairs[:, 0], pairs[:, 1]
    assert np.all(np.diff(stamps) >= 0), stamps  # one clock, forward only
    # a reading is stamped with the end of the period it was read in; Zenoh may deliver
    # the next clock before it, or it the clock before
    assert np.all(np.abs(stamps - clocks) <= 0.04 + 1e-9), np.c_[stamps, clocks][:10]


class Walker(threading.Thread):
    """Velocity commands at 10 Hz (wall) until stopped, as a console sends them."""

    def __init__(self, zsession, robot: str, vx: float = 0.12):
        super().__init__(daemon=True)
        self.pub = zsession.declare_publisher(keys.CMD_VELOCITY.expr(robot))
        self.vx, self.halt = vx, threading.Event()

    def run(self) -> None:
        seq = 0
        while not self.halt.wait(0.1):
            seq += 1
            cmd = VelocityCommand(vx=self.vx)
            cmd.header.seq = seq
            cmd.header.stamp.FromNanoseconds(time.time_ns())
            self.pub.put(codec.encode(cmd))

    def stop(self) -> None:
        self.halt.set()
        self.join()
        self.pub.undeclare()


def _sim_s(pose) -> float:
    return pose.header.stamp.seconds + pose.header.stamp.nanos * 1e-9


def test_the_serial_cable_pulled_and_back_the_firmware_holds_and_the_bridge_resumes(
    built, start_service, zsession, robot_name
):
    """The real firmware's watchdog holds the stance while the pty is gone; the bridge
    reports the loss, reopens the device when a fresh pty is back, pushes its
    configuration again, and the gait walks on; nothing is restarted. Waits are on the
    harness's clock (a loaded machine runs it slower than real time)."""
    from ragno.cli.params import query

    poses = Poses(zsession, robot_name)
    bridge_health: list = []
    sub = zsession.declare_subscriber(
        keys.HEALTH.expr(robot_name, "bridge"),
        lambda s: bridge_health.append(codec.decode(keys.HEALTH, s.payload.to_bytes())),
    )
    walker = Walker(zsession, robot_name)
    try:
        hil = start_service("hil", "--no-build", "--realtime-factor", "1")
        gait = start_service("gait")
        assert wait_until(lambda: len(poses.joints) > 10 and poses.last() is not None, 30), (
            hil.output()[-3000:] + gait.output()[-2000:]
        )
        start = poses.last()
        walker.start()
        assert wait_until(lambda: poses.last().x - start.x > 0.03, 60), hil.output()[-2000:]

        t_pull = time.monotonic()
        query(zsession, robot_name, "hil", {"serial_link_down": True}, 5)

        def lost() -> bool:
            return any(
                h.state == Health.STATE_ERROR and "tty" in h.detail for h in bridge_health[-5:]
            )

        assert wait_until(lost, 20), [(h.state, h.detail) for h in bridge_health[-5:]]
        t_error = time.monotonic() - t_pull
        # the watchdog (250 ms) and the motion settle, then 1 s of the robot held
        t_settle = _sim_s(poses.last()) + 1.0
        assert wait_until(lambda: _sim_s(poses.last()) > t_settle + 1.0, 60)
        with poses.lock:
            held = [m for _, m in poses.poses if _sim_s(m) >= t_settle]
        x = np.array([p.x for p in held])
        assert len(held) > 10 and np.ptp(x) < 0.01, x  # the firmware holds: no walking on
        assert min(p.z for p in held) > 0.045  # on its legs

        t_plug = time.monotonic()
        query(zsession, robot_name, "hil", {"serial_link_down": False}, 5)
        x_back = poses.last().x
        assert wait_until(lambda: poses.last().x - x_back > 0.03, 60), (
            hil.output()[-3000:] + gait.output()[-1000:]
        )
        t_resume = time.monotonic() - t_plug
        ok = lambda: bridge_health[-1].state == Health.STATE_OK  # noqa: E731
        assert wait_until(ok, 10), (bridge_health[-1].state, bridge_health[-1].detail)
        last = bridge_health[-1]
        assert last.stats.get("reconnects", 0) >= 1, last.stats
        assert last.stats.get("config_ok") == 1.0
        assert hil.proc.poll() is None and gait.proc.poll() is None
        assert "firmware halted" not in hil.output()
        print(
            f"\nhil serial cable pulled: the bridge reported it {t_error:.2f} s later, the "
            f"firmware's watchdog held; walking again {t_resume:.2f} s (wall) after it was "
            "back"
        )
    finally:
        if walker.is_alive():
            walker.stop()
        sub.undeclare()
        poses.close()


def test_a_terminated_hil_run_leaves_no_process_behind(built, tmp_path):
    """SIGTERM to `ragno run --profile hil` (a user's kill, a CI timeout) stops the whole
    stack: the services, the harness and the hil's own child, the bridge."""
    from conftest import RAGNO, terminate_when_up

    (tmp_path / "walk.yaml").write_text(
        "name: long-walk\nterrain: {kind: flat}\ngait: {type: tripod}\n"
        "timeline:\n  - {t: 0.3, velocity: {vx: 0.1}}\nduration: 600\n"
    )
    argv = [RAGNO, "run", str(tmp_path / "walk.yaml"), "--profile", "hil", "--lockstep"]
    terminate_when_up(argv, tmp_path / "run.log", "bridge")
