"""The HIL service's coupling to the physics: the engine's external servo-target hook."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from ragno.services.hil.coupling import Coupling
from ragno.services.hil.faults import Faults

from ragno.robot import kinematics
from ragno.scenario import parse_scenario
from ragno.twin.engine import EngineParams, SimEngine


def engine() -> SimEngine:
    return SimEngine(
        parse_scenario("name: t\nduration: 60\nterrain: {kind: flat}\n"),
        EngineParams(control_rate=500.0),
    )


def run(e: SimEngine, seconds: float) -> None:
    for _ in range(int(round(seconds / e.period))):
        e.step()


def test_external_targets_with_a_per_servo_enable():
    e = engine()
    q0 = e.joint_angles()
    q = q0.copy()
    q[3] += 0.2  # leg 1's coxa turns
    on = np.ones(18, dtype=bool)
    on[0:3] = False  # leg 0 gets no pulses: limp
    e.set_servo_targets(q, on)
    assert e.servos.enabled
    run(e, 0.5)
    assert abs(e.joint_angles()[3] - q[3]) < 0.03, e.joint_angles()[3]
    assert np.all(e.d.ctrl[0:3] == 0.0)  # no drive torque on the limp servos...
    assert np.any(e.d.ctrl[3:] != 0.0)  # ...the others hold the body up
    assert e.truth_msg().z > 0.045
    # nan keeps the present target (a servo that never had a pulse: its start pose)
    e.set_servo_targets(np.full(18, np.nan), np.ones(18, dtype=bool))
    assert e.servos.commanded[3] == pytest.approx(q[3])
    assert not e._some_limp
    run(e, 0.1)
    assert np.any(e.d.ctrl[0:3] != 0.0)  # enabled again: driven
    # none enabled: all limp, as the sim's relax
    e.set_servo_targets(q0, np.zeros(18, dtype=bool))
    assert not e.servos.enabled
    with pytest.raises(ValueError):
        e.set_servo_targets(q0[:17], on[:17])
    with pytest.raises(ValueError):
        e.set_servo_targets(np.full(18, np.inf), on)


def test_hil_pulses_drive_through_the_hook():
    """Coupling._drive: a pulse -> its target; never pulsed -> start pose, driven;
    pulses stopped -> that servo alone goes limp (no longer all-or-nothing)."""
    e = engine()
    q0 = e.joint_angles()
    c = SimpleNamespace(engine=e, pulsed=np.zeros(18, dtype=bool), faults=Faults.none())
    w = np.zeros(18)
    w[3:] = kinematics.angles_to_pulses_us(q0)[3:]
    Coupling._drive(c, w)
    assert e.servos.enabled and not e._some_limp  # leg 0 never pulsed: start pose
    start = np.asarray(kinematics.standing_joints(), float).reshape(18)
    assert np.allclose(e.servos.commanded[0:3], start[0:3])
    assert np.allclose(e.servos.commanded[3:], q0[3:], atol=0.002)
    w[0:3] = 1500.0
    Coupling._drive(c, w)
    w[0:3] = 0.0  # leg 0's pulses stop
    Coupling._drive(c, w)
    assert e.servos.enabled and list(np.flatnonzero(e._limp)) == [0, 1, 2]
    Coupling._drive(c, np.zeros(18))  # all stop: motors off
    assert not e.servos.enabled


def _waiting_hil(gait_alive: bool):
    """A HilService past its first answer, with only what `_wait_for_tick` reads."""
    import queue

    from ragno.services.hil.service import HilService

    svc = HilService.__new__(HilService)
    svc.cfg = SimpleNamespace(lockstep_timeout=0.05, lockstep_repeat=0.02, lockstep_resend=0.5)
    svc.node = SimpleNamespace(stopping=False)
    svc.c = SimpleNamespace(sync_s=0.001, boot_step=lambda: None, engine=None)
    svc.commands = queue.Queue()
    svc.clock_pub = SimpleNamespace(put=lambda msg: None)
    svc._clock_msg = lambda: None
    svc.answered, svc.timeouts, svc.resent, svc.gait_alive = True, 0, 0, gait_alive
    return svc


def test_lockstep_hil_waits_for_a_live_slow_gait_and_not_for_a_dead_one():
    import threading
    import time

    svc = _waiting_hil(gait_alive=True)
    late = threading.Timer(0.3, lambda: svc.commands.put(SimpleNamespace(tick=7)))
    late.start()
    t0 = time.monotonic()
    svc._wait_for_tick(7)  # six timeouts long: a live gait is only slow
    assert time.monotonic() - t0 >= 0.25
    assert svc.timeouts == 0 and svc.answered
    late.join()

    gone = _waiting_hil(gait_alive=False)
    gone._wait_for_tick(7)  # nobody answers: the tick goes on after one timeout
    assert gone.timeouts == 1
