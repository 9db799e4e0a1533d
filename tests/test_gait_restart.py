"""A gait (re)started from any reachable posture recovers: feet in the air put down, legs
re-placed one at a time, then it walks — stable and reachable at every tick (perfect robot).

The end-to-end case is tests/test_stack_resilience.py (the gait service killed mid-walk,
the robot held by the firmware watchdog wherever its feet were).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from kinsim import KinematicWalk

from ragno.gait import GaitSettings
from ragno.gait.engine import GaitEngine, Sensors
from ragno.gait.footing import AIR_TOL, ground_feet
from ragno.robot import kinematics, stability

DT = 0.02
POSE0 = kinematics.standing_body_pose()


@functools.lru_cache(maxsize=8)
def snapshots(twist, n: int = 24, gait: str = "tripod", start: float = 2.0):
    """(q, feet clearly in the air) of a walk at n instants over its steady cycle (a tick
    apart at 50 Hz the cycle is 35 ticks: every instant of the tripod, both tripods at their
    stride ends and swing feet at every height)."""
    kw = KinematicWalk(GaitSettings(gait=gait)).run(start, [(0.0, {"velocity": twist})])
    ticks = int(round(GaitSettings().period(gait) / DT))
    out = []
    for k in range(max(n, ticks)):
        kw.step()
        if k % max(1, ticks // n) == 0 or k < n:
            up = kw.eng.feet[:, 2] - kw.eng.ground_z() > 2 * AIR_TOL
            out.append((kw.eng.q.copy(), up))
    return out[:n] if len(out) >= n else out


def restart(q, twist, contacts=None, seconds: float = 6.0, settings=None):
    """A fresh engine on the perfect robot from measured joints q; the ticks."""
    eng = GaitEngine(settings or GaitSettings())
    eng.set_velocity(*twist)
    ticks, meas = [], np.asarray(q, dtype=float)
    for k in range(int(round(seconds / DT))):
        tk = eng.step(10.0 + k * DT, Sensors(joints=meas, contacts=contacts if k == 0 else None))
        ticks.append(tk)
        meas = tk.q  # exact servos
    return eng, ticks


def check_recovery(q0, ticks, twist, within: float = 4.0) -> None:
    q = np.array([tk.q for tk in ticks])
    stance = np.array([tk.stance for tk in ticks])
    # no jump from the measured pose at the first tick
    assert np.abs(q[0] - q0).max() < 0.05
    assert np.abs(np.diff(q, axis=0)).max() < 0.2
    # statically stable at every tick (independent check on the commanded joints)
    m = np.asarray(stability.stability_margin(np.broadcast_to(POSE0, (len(q), 6)), q, stance))
    assert m.min() > 0, f"margin {m.min():.4f} at tick {int(np.argmin(m))}"
    # every commanded foot reachable: the joints put the feet exactly there, in limits
    np.testing.assert_allclose(kinematics.feet_body(q), [tk.feet for tk in ticks], atol=1e-9)
    assert np.all(kinematics.within_limits(q))
    # walking at the commanded speed again within `within` s, and it stays so
    v = np.array([tk.twist for tk in ticks])
    full = np.flatnonzero(np.all(np.abs(v - twist) < 0.05 * np.abs(twist).max() + 1e-6, axis=1))
    assert len(full) and full[0] * DT < within, (
        f"walking after {full[0] * DT if len(full) else None} s"
    )
    assert np.all(np.abs(v[-10:] - twist) < 1e-6)
    assert not any(tk.clamp_reason for tk in ticks[-10:])


@pytest.mark.parametrize("k", range(24))
def test_restart_from_a_tripod_walk_at_any_instant(k):
    twist = (0.10, 0.0, 0.0)
    q, swing = snapshots(twist)[k]
    eng, ticks = restart(q, twist)
    check_recovery(q, ticks, twist)
    first = ticks[0]  # the feet found in the air are put down first, where they are
    assert np.all(first.swing[swing])
    if swing.any():  # and nothing lifts before they are down
        assert not any("re-placed" in e for e in first.events)


def test_restart_with_the_foot_switches_and_at_speed_and_turning():
    for twist in ((0.16, 0.0, 0.0), (0.06, 0.04, 0.3), (-0.08, 0.0, 0.0)):
        for q, swing in snapshots(twist, n=6):
            _, ticks = restart(q, twist, contacts=~swing)
            check_recovery(q, ticks, twist)


def test_restart_from_a_wave_walk_and_into_other_gaits():
    for q, _ in snapshots((0.03, 0.0, 0.0), n=6, gait="wave", start=3.0):
        for gait, twist in (("tripod", (0.12, 0.0, 0.0)), ("wave", (0.03, 0.0, 0.0))):
            _, ticks = restart(q, twist, settings=GaitSettings(gait=gait), seconds=7.0)
            check_recovery(q, ticks, twist, within=5.0)


def test_restart_with_feet_beyond_the_stride_and_high_in_the_air():
    """Feet outside anything the stride limiter would plan: the stance feet 50 mm back
    (past the stride's end), one tripod 30 mm up, some at different heights."""
    rng = np.random.default_rng(3)
    for trial in range(6):
        feet = kinematics.feet_body(kinematics.standing_joints())
        feet[:, 0] += rng.uniform(-0.045, 0.045, 6)
        feet[:, 1] += rng.uniform(-0.02, 0.02, 6)
        up = (
            np.array([1, 0, 1, 0, 1, 0], bool) if trial % 2 else ~np.array([1, 0, 1, 0, 1, 0], bool)
        )
        feet[up, 2] += rng.uniform(0.005, 0.03, 3)
        q, ok = kinematics.joints_from_feet_body(feet, raise_on_error=False)
        assert ok.all()
        if stability.stability_margin(POSE0, q, ~up) <= 0.005:
            continue  # not a posture the robot could be held in
        assert np.array_equal(ground_feet(feet), ~up)
        _, ticks = restart(q, (0.10, 0.0, 0.0))
        check_recovery(q, ticks, (0.10, 0.0, 0.0), within=4.5)


def test_ground_feet_from_geometry_and_switches():
    feet = kinematics.feet_body(kinematics.standing_joints())
    assert ground_feet(feet).all()
    feet[[0, 4], 2] += 2 * AIR_TOL
    assert list(ground_feet(feet)) == [False, True, True, True, False, True]
    contacts = np.array([1, 1, 0, 1, 1, 1], bool)
    assert np.array_equal(ground_feet(feet, contacts), contacts)


def test_standing_start_does_not_recover_and_stop_interrupts_a_recovery():
    eng, ticks = restart(kinematics.standing_joints(), (0.1, 0.0, 0.0), seconds=0.5)
    assert not eng.recovering and ticks[-1].swing.any()
    q, _ = snapshots((0.1, 0.0, 0.0))[5]
    eng = GaitEngine()
    eng.set_velocity(0.1, 0, 0)
    meas = q
    for k in range(60):
        if k == 20:
            eng.command(action="stop")
        tk = eng.step(k * DT, Sensors(joints=meas))
        meas = tk.q
        if k < 20:
            assert tk.mode.startswith("recovering") or tk.mode == "walking"
    assert not tk.swing.any() and tk.mode == "stopped"
    assert np.abs(tk.twist).max() == 0.0


@pytest.mark.parametrize("leg", [0, 3, 4])
def test_the_same_engine_retaking_its_posture_mid_stride_walks_every_leg(leg):
    """The climb hands back to the gait so: the engine takes the posture it left (`reset`)
    while its scheduler was stepping, with a leg it had lifted now standing near its
    neutral point (the climb put it down there). That leg gets a liftoff again: before, it
    kept none, never lifted, and the governor held the body at its reach limit for ever."""
    twist = (0.04, 0.0, 0.0)
    kw = KinematicWalk(GaitSettings(gait="wave")).run(4.0, [(0.0, {"velocity": twist})])
    while not kw.eng.sched.swing[leg]:
        kw.step()
    for _ in range(3):
        kw.step()
    eng = kw.eng
    feet = eng.feet.copy()
    feet[leg] = eng.neutral_points()[leg]  # down at its neutral point, within RECOVER_TOL
    q = kinematics.joints_from_feet_body(feet)
    t0 = kw.k * DT
    eng.reset(q, t0)
    kw.run(t0 + 30.0)
    rec = kw.record()
    lifts = np.sum(rec.stance[:-1] & ~rec.stance[1:], axis=0)
    assert np.all(lifts >= 3), lifts  # every leg steps, the re-taken one too
    walked = rec.pose[-1, 0] - rec.pose[0, 0]
    assert walked > 0.8 * twist[0] * 30.0, walked
    assert not any("reach limit" in r for r in rec.reasons[-500:])
