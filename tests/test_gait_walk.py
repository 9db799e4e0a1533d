"""The gait engine on a perfect robot: support sets, margins, continuity, reach, speed, stop."""

from __future__ import annotations

import numpy as np
import pytest
from kinsim import KinematicWalk, walk

from ragno.gait import GaitSettings
from ragno.gait.engine import GaitEngine, Sensors
from ragno.gait.patterns import pattern
from ragno.robot import kinematics

MIN_FEET = {"tripod": 3, "ripple": 4, "wave": 5}
# Per 20 ms tick: a swing foot moves at most this far (~1 m/s), a joint at most this much.
MAX_FOOT_STEP = 0.02
MAX_JOINT_STEP = 0.2
DIRECTIONS = {
    "forward": (0.12, 0.0, 0.0),
    "backward": (-0.10, 0.0, 0.0),
    "sideways": (0.0, 0.08, 0.0),
    "slantwise": (0.06, -0.06, 0.0),
    "turn-in-place": (0.0, 0.0, 0.6),
    "turn-walking": (0.08, 0.0, 0.3),
}


def check_walk(rec, min_feet: int | None = None, skip: float = 0.0) -> None:
    """The invariants of every walk, at every tick."""
    k = rec.t >= skip
    assert np.all(rec.margin[k] > 0), (
        f"margin {rec.margin[k].min():.4f} at t={rec.t[k][np.argmin(rec.margin[k])]:.2f}"
    )
    if min_feet is not None:
        assert rec.stance[k].sum(axis=1).min() >= min_feet
    steps = np.linalg.norm(np.diff(rec.feet_world, axis=0), axis=-1)  # (k-1, 6)
    assert steps.max() < MAX_FOOT_STEP, f"a foot jumped {steps.max() * 1000:.1f} mm"
    assert np.abs(np.diff(rec.q, axis=0)).max() < MAX_JOINT_STEP
    # a stance foot stays where it is on the ground (to round-off)
    both = rec.stance[1:] & rec.stance[:-1]
    assert steps[both].max(initial=0.0) < 1e-9
    # every commanded foot point was reachable: the joints put the feet exactly there
    np.testing.assert_allclose(kinematics.feet_body(rec.q), rec.feet, atol=1e-9)
    assert np.all(kinematics.within_limits(rec.q))


@pytest.mark.parametrize("gait", ["tripod", "ripple", "wave"])
def test_each_gait_walks_with_its_support_set(gait):
    v = {"tripod": 0.12, "ripple": 0.08, "wave": 0.03}[gait]
    rec = walk(
        GaitSettings(gait=gait),
        [(0.0, {"velocity": (v, 0.0, 0.0)})],
        duration=1.5 + 1.2 * GaitSettings().period(gait),
    )
    check_walk(rec, MIN_FEET[gait])
    period = GaitSettings().period(gait)
    steady = rec.t > rec.t[-1] - GaitSettings().period(gait)  # the last whole cycle
    assert rec.twist[steady, 0].mean() == pytest.approx(v, rel=0.02)
    # every leg steps, the pattern's share of the cycle in swing
    duty = pattern(gait).duty
    swing_share = 1 - rec.stance[steady].mean(axis=0)
    np.testing.assert_allclose(swing_share, 1 - duty, atol=0.06)
    assert period > 0


@pytest.mark.parametrize("name", list(DIRECTIONS))
def test_omnidirectional(name):
    twist = DIRECTIONS[name]
    rec = walk(GaitSettings(), [(0.0, {"velocity": twist})], duration=3.0)
    check_walk(rec, 3)
    assert not any(rec.reasons[-10:])  # nothing clamped
    np.testing.assert_allclose(rec.twist[-1], twist, atol=1e-6)
    # the body really moved that way (integrated exactly on the perfect robot)
    if twist[2] == 0:
        d = rec.pose[-1, :2] - rec.pose[0, :2]
        assert (
            np.dot(d, twist[:2]) / np.linalg.norm(twist[:2])
            > 0.5 * np.linalg.norm(twist[:2]) * 3.0 * 0.8
        )


def test_tripod_reaches_the_papers_speed():
    rec = walk(GaitSettings(), [(0.0, {"velocity": (0.16, 0.0, 0.0)})], duration=3.0)
    check_walk(rec, 3)
    assert rec.twist[-50:, 0].min() >= 0.16 - 1e-9
    assert not any(rec.reasons[-50:])


def test_too_fast_is_clamped_with_a_reason():
    rec = walk(GaitSettings(gait="wave"), [(0.0, {"velocity": (0.3, 0.1, 0.0)})], duration=3.0)
    check_walk(rec, 5)
    assert rec.reasons[-1].startswith("reach") and "leg" in rec.reasons[-1]
    v = rec.twist[-1]
    assert 0 < v[0] < 0.1 and v[1] == pytest.approx(v[0] / 3)  # direction kept


def test_stop_holds_a_stable_stance():
    kw = KinematicWalk().run(2.3, [(0.0, {"velocity": (0.14, 0.0, 0.0)})])
    assert kw.eng.sched.swing.any()
    kw.run(3.5, [(2.3, {"action": "stop"})])
    rec = kw.record()
    check_walk(rec, 3)
    after = rec.t >= 2.3 + 0.25
    assert rec.stance[after].all()  # all feet down within 0.25 s
    assert np.abs(np.diff(rec.feet[after], axis=0)).max() < 1e-9  # and nothing moves
    assert kw.eng.step(3.6).mode == "stopped"


def test_sit_and_stand_up_again():
    kw = KinematicWalk(GaitSettings()).run(1.0)
    kw.run(3.5, [(1.0, {"action": "sit"})])
    assert kw.eng.height.h == pytest.approx(kw.eng.s.sit_height, abs=1e-4)
    kw.run(6.0, [(3.5, {"action": "stand"})])
    assert kw.eng.height.h == pytest.approx(kw.eng.s.body_height, abs=1e-4)
    rec = kw.record()
    check_walk(rec, 6)


def test_params_change_online_while_walking():
    kw = KinematicWalk().run(2.0, [(0.0, {"velocity": (0.1, 0.0, 0.0)})])
    kw.run(
        6.0,
        [
            (
                2.0,
                {
                    "changes": {
                        "step_height": 0.025,
                        "tripod_period": 0.9,
                        "tripod_duty": 0.6,
                        "body_height": 0.08,
                    }
                },
            )
        ],
    )
    rec = kw.record()
    check_walk(rec, 3)
    assert kw.eng.height.h == pytest.approx(0.08, abs=1e-4)
    late = rec.t > 4.5
    assert rec.feet[late][:, :, 2].max() - rec.feet[late][:, :, 2].min() == pytest.approx(
        0.025, abs=0.002
    )  # the new step height
    assert (1 - rec.stance[late].mean()) == pytest.approx(0.4, abs=0.06)  # the new duty


def test_no_joint_state_holds_then_initialises_from_it():
    eng = GaitEngine()
    first = eng.step(0.0)
    assert first.q is None and first.mode.startswith("waiting")
    q = kinematics.standing_joints()
    tick = eng.step(0.02, Sensors(joints=q))
    np.testing.assert_allclose(tick.q, q, atol=1e-6)  # no jump from the measured pose
    eng.set_velocity(0.1, 0, 0)
    for k in range(20):
        tick = eng.step(0.04 + 0.02 * k, Sensors(joints=q))
    assert tick.swing.any()
    for k in range(20):  # the state stops arriving
        tick = eng.step(0.5 + 0.02 * k, Sensors(joints=q, state_ok=False))
    assert not tick.swing.any() and tick.mode.startswith("no joint state")
    assert tick.margin > 0.01
