"""A robot time base that restarts (a sim restarted, another robot source) is followed: the
gait walks on the new clock at once instead of freezing at the old one (issue 16)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from conftest import wait_until
from test_gait_service import FIRST_TICK, Q0, Probe, _wait_alive

from ragno.msgs import Clock, VelocityCommand, keys
from ragno.msgs.stamps import TimeBase

OLD_CLOCK = 200.0  # s: the first robot had run this long when it restarted
RATE = 50.0


def test_time_base_restart_detected_once():
    tb = TimeBase()
    assert not tb.restarted(200.0)
    assert not tb.restarted(199.5)  # a late message, not a new clock
    assert not tb.restarted(200.02)
    assert tb.restarted(0.0) and tb.restarts == 1
    assert not tb.restarted(0.02) and not tb.restarted(0.04)
    assert tb.latest == pytest.approx(0.04)


@pytest.fixture
def probe(zsession, robot_name):
    p = Probe(zsession, robot_name)
    yield p
    p.close()


def _stamps(cmds) -> np.ndarray:
    return np.array([m.header.stamp.ToNanoseconds() * 1e-9 for _, m in cmds])


def _feed(probe, stop: threading.Event, t0: float) -> threading.Thread:
    """Robot state at RATE on a robot clock that starts at t0 now."""

    def loop():
        start = time.monotonic()
        while not stop.is_set():
            probe.state(t0 + time.monotonic() - start)
            time.sleep(1.0 / RATE)

    th = threading.Thread(target=loop, daemon=True)
    th.start()
    return th


@pytest.mark.slow
def test_real_time_gait_follows_a_restarted_robot_clock(start_service, zsession, robot_name, probe):
    svc = start_service("gait", "--rate-hz", "50")
    _wait_alive(zsession, robot_name, svc)
    stop = threading.Event()
    feeder = _feed(probe, stop, OLD_CLOCK)
    try:
        assert wait_until(lambda: len(probe.cmds) > 10, 5), svc.output()
    finally:
        stop.set()
        feeder.join()
    # the robot restarts: its clock begins again at zero
    n0 = len(probe.cmds)
    stop = threading.Event()
    feeder = _feed(probe, stop, 0.0)
    try:
        assert wait_until(lambda: len(probe.cmds) > n0 + 10, 5), svc.output()
        for _ in range(5):
            probe.put(keys.CMD_VELOCITY, VelocityCommand(vx=0.1), t=1.0)
        # it walks: swing legs within a step, commands stamped on the new clock
        assert wait_until(lambda: any(lp.swing for lp in probe.phases[-1][1].legs), 3), svc.output()
        recent = _stamps(probe.cmds[-10:])
        assert recent.max() < 20.0 and np.all(np.diff(recent) > 0), recent
        assert not np.allclose(probe.cmds[-1][1].position, Q0, atol=1e-3)
    finally:
        stop.set()
        feeder.join()
    assert "time went back from 2" in svc.output()


@pytest.mark.slow
def test_lockstep_gait_follows_a_restarted_sim_clock(start_service, zsession, robot_name, probe):
    svc = start_service("gait", "--lockstep")
    _wait_alive(zsession, robot_name, svc)

    def tick(k: int, t: float):
        probe.state(t)
        wait = 3 if probe.cmds else FIRST_TICK
        probe.put(keys.SIM_CLOCK, Clock(tick=k, sim_time=t, lockstep=True), t)
        assert wait_until(lambda: probe.cmds and probe.cmds[-1][1].tick == k, wait), (
            f"no answer to tick {k} at t={t:.2f}\n{svc.output()}"
        )
        return probe.cmds[-1][1]

    for k in range(1, 11):
        tick(k, OLD_CLOCK + k * 0.02)
    # a new sim: ticks and time from the start again; a velocity command on its clock
    probe.put(keys.CMD_VELOCITY, VelocityCommand(vx=0.12), t=0.1)
    time.sleep(0.2)
    answers = [tick(k, (k - 1) * 0.02) for k in range(1, 41)]
    stamps = np.array([a.header.stamp.ToNanoseconds() * 1e-9 for a in answers])
    np.testing.assert_allclose(stamps, np.arange(40) * 0.02, atol=1e-6)
    moved = [i for i, a in enumerate(answers) if not np.allclose(a.position, Q0, atol=1e-9)]
    assert moved, "the gait stayed frozen at the old sim's clock\n" + svc.output()
    assert "time went back" in svc.output()


class _Phase:
    def __init__(self, swing: bool, touchdown_in: float):
        self.swing, self.touchdown_in = swing, touchdown_in


def test_reflex_aligner_follows_a_restarted_gait_clock():
    """Phases held on the old clock would hold back every phase of the new one: the
    restarted clock is noticed and the new phases reach the monitor."""
    from ragno.services.reflex.align import PhaseAligner
    from ragno.services.reflex.main import ReflexSettings
    from ragno.services.reflex.monitor import ReflexMonitor

    al = PhaseAligner(ReflexMonitor(ReflexSettings()))
    down = [_Phase(False, 0.0)] * 6
    for k in range(10):  # the old clock: commands, phases not yet reached by the robot
        al.on_command(k + 1, OLD_CLOCK + 0.02 * k)
        al.on_phase(down, OLD_CLOCK + 0.02 * k)
    al.on_joints([False] * 6, 1, OLD_CLOCK)
    lift = [_Phase(True, 0.35)] + down[1:]
    for k in range(5):  # the new clock: lf lifts at once
        al.on_command(100 + k, 0.02 * k)
        al.on_phase(lift, 0.02 * k)
    assert al.timebase.restarts == 1
    al.on_joints([False] * 6, 103, 0.06)  # the robot runs command 103 (stamp 0.06)
    al.on_contacts([False] + [True] * 5, 0.06)
    assert al.monitor.swing[0] is True


def test_planner_pose_history_follows_a_restarted_clock():
    """Old poses never aged out (the history grew without bound) and answered lookups."""
    from ragno.services.planner.navigate import PoseHistory

    h = PoseHistory(keep_s=3.0)
    for k in range(200):
        h.add(OLD_CLOCK + 0.02 * k, 1.0, 0.0, 0.0)
    for k in range(400):
        h.add(0.02 * k, 0.0, 2.0, 0.0)
    assert len(h._poses) <= 3.0 / 0.02 + 2
    assert h.at(OLD_CLOCK) is None and h.at(7.9) == (0.0, 2.0, 0.0)


def test_console_forgets_stamps_of_a_restarted_sim_clock():
    """A stop repeated at a stamp of the old clock would wait at the gait until the new
    clock reached it, and stop the robot then."""
    from ragno.services.console.operator import Publishers

    now = [OLD_CLOCK]
    sent: list = []

    class Pub:
        def put(self, msg, stamp=None):
            sent.append(stamp)

    pubs = Publishers(Pub(), Pub(), Pub(), lambda: now[0])
    pubs.put_velocity((0.1, 0.0, 0.0), stamp=OLD_CLOCK + 2.0)  # a short step, held
    assert pubs.held_after_now() == OLD_CLOCK + 2.0
    now[0] = 0.5  # the sim restarted
    assert pubs.held_after_now() is None
    pubs.put_velocity((0.0, 0.0, 0.0))
    assert sent[-1] == 0.5
