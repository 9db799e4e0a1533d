"""Unit tests of the gait library's parts: patterns, foot paths, scheduler, strides, posture."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ragno.gait import PATTERNS, RIPPLE, TRIPOD, WAVE, GaitSettings, LegScheduler, min_feet_down
from ragno.gait.engine import GaitEngine
from ragno.gait.footing import max_lift
from ragno.gait.heading import HeadingHold, LegYawRate
from ragno.gait.odometry import Odometry
from ragno.gait.patterns import NEIGHBOURS, pattern
from ragno.gait.posture import Leveler
from ragno.gait.settings import ConfigError
from ragno.gait.stride import CycleSpec, StrideLimiter, cycle_feet
from ragno.gait.terrain import Terrain
from ragno.gait.trajectory import body_motion, carry, ease, lift, swing_step
from ragno.robot import kinematics
from ragno.robot.geometry import TRIPODS, WAVE_ORDER, neutral_stance

NEUTRAL = neutral_stance()


# ------------------------------------------------------------------------ patterns
@pytest.mark.parametrize("p, feet", [(TRIPOD, 3), (RIPPLE, 4), (WAVE, 5)])
def test_support_sets_of_each_pattern(p, feet):
    assert min_feet_down(p) == feet
    assert p.min_support == feet
    for duty in np.linspace(p.duty_min, p.duty_max, 5):
        assert min_feet_down(p, duty) >= feet


def test_duty_factors_and_the_papers_beats():
    assert TRIPOD.duty == 0.5 and RIPPLE.duty == pytest.approx(2 / 3)
    assert WAVE.duty == pytest.approx(5 / 6)
    # tripod: the two tripods of ragno.robot.geometry alternate, each half a cycle in the air
    for phi in np.linspace(0, 1, 40, endpoint=False) + 0.01:
        down = set(np.flatnonzero(TRIPOD.stance(phi)))
        assert down in (set(TRIPODS[0]), set(TRIPODS[1]))
    # wave: six beats, one leg in the air in each, back to front (WAVE_ORDER)
    for beat, leg in enumerate(WAVE_ORDER):
        up = np.flatnonzero(~WAVE.stance((beat + 0.5) / 6))
        assert list(up) == [leg]


@pytest.mark.parametrize("p", list(PATTERNS.values()), ids=list(PATTERNS))
def test_no_two_neighbours_in_the_air(p):
    for phi in (np.arange(720) + 0.5) / 720:
        up = ~p.stance(phi)
        assert not any(up[a] and up[b] for a, b in NEIGHBOURS), (p.name, phi)


def test_pattern_lookup_and_duty_check():
    assert pattern("wave") is WAVE and pattern(1) is TRIPOD
    with pytest.raises(ValueError, match="unknown gait"):
        pattern("gallop")
    with pytest.raises(ValueError, match="fewer than 5 feet"):
        WAVE.check_duty(0.7)


# ----------------------------------------------------------------------- foot paths
def test_carry_is_the_exact_inverse_body_motion():
    twist = (0.1, -0.05, 0.7)
    p = NEUTRAL.copy()
    stepped = p.copy()
    for _ in range(50):
        stepped = carry(stepped, twist, 0.02)
    np.testing.assert_allclose(stepped, carry(p, twist, 1.0), atol=1e-12)
    np.testing.assert_allclose(carry(carry(p, twist, 0.3), twist, -0.3), p, atol=1e-12)
    dx, dy, th = body_motion((0.1, 0.0, 0.0), 2.0)
    assert (float(dx), float(dy), float(th)) == pytest.approx((0.2, 0.0, 0.0))


def test_swing_blend_is_continuous_and_lands_on_a_moving_target():
    base = np.array([0.0, 0.0, -0.06])
    target = np.array([0.05, 0.0, -0.06])
    us = np.linspace(0, 1, 21)
    path = [base]
    for k in range(1, len(us)):
        if k == 10:
            target = target + [0.02, 0.01, 0.0]  # the command changed mid-swing
        path.append(swing_step(path[-1], target, us[k - 1], us[k]))
    path = np.array(path)
    assert np.abs(np.diff(path, axis=0)).max() < 0.01
    np.testing.assert_allclose(path[-1], target, atol=1e-12)
    assert ease(0.0) == 0 and ease(1.0) == 1 and lift(0.0) == 0 and lift(0.5) == 1


def test_steady_cycle_stance_feet_centre_on_neutral():
    spec = CycleSpec(TRIPOD, 0.5, 0.8, 0.015, -0.065, 0.09)
    feet, stance, aep, pep = cycle_feet(NEUTRAL, (0.1, 0.0, 0.0), spec, samples=40)
    np.testing.assert_allclose((aep + pep)[:, :2] / 2, NEUTRAL[:, :2], atol=1e-9)
    np.testing.assert_allclose(aep[:, 0] - pep[:, 0], 0.1 * 0.4, atol=1e-9)
    assert stance.sum(axis=1).min() == 3
    assert feet[~stance][:, 2].max() > -0.065 + 0.01  # swings are lifted


# --------------------------------------------------------------------------- stride
@pytest.fixture(scope="module")
def limiter():
    return StrideLimiter(NEUTRAL)


def _spec(p=TRIPOD, **kw):
    base = dict(
        pattern=p, duty=p.duty, period=p.period, step_height=0.015, stance_z=-0.065, stride_max=0.09
    )
    base.update(kw)
    return CycleSpec(**base)


def test_feasible_commands_are_not_clamped(limiter):
    for twist in [
        (0.1, 0, 0),
        (0, 0.08, 0),
        (-0.1, 0, 0),
        (0.06, 0.06, 0),
        (0, 0, 0.6),
        (0.06, 0, 0.3),
    ]:
        r = limiter.limit(twist, _spec())
        assert r.scale == 1.0 and r.reason == "", (twist, r)


@pytest.mark.parametrize(
    "spec_kw, twist, word",
    [
        ({"stride_max": 0.03}, (0.12, 0, 0), "stride"),
        ({"pattern": WAVE, "duty": 5 / 6, "period": 2.1}, (0.2, 0, 0), "reach"),
        ({"step_height": 0.02}, (0.2, 0, 0), "servo speed"),
        ({}, (0.0, 0.0, 3.0), ""),
    ],
)
def test_clamping_says_why(limiter, spec_kw, twist, word):
    spec = _spec(**spec_kw)
    r = limiter.limit(twist, spec)
    assert r.scale < 1.0
    assert word in r.reason and r.reason
    np.testing.assert_allclose(r.twist, r.scale * np.asarray(twist))
    # the clamped command is walkable, a little more is not
    ev = limiter.evaluate([r.twist, np.asarray(twist) * min(1.0, r.scale + 0.1)], spec)
    assert ev["feasible"][0] and not ev["feasible"][1]


def test_stability_and_collision_limits(limiter):
    strict = StrideLimiter(NEUTRAL, min_margin=0.045)
    r = strict.limit((0.1, 0.0, 0.0), _spec())
    assert r.scale < 1 and r.reason.startswith("stability")
    close = StrideLimiter(NEUTRAL, min_clearance=0.06)  # the legs stand 77 mm apart
    r = close.limit((0.15, 0.0, 0.0), _spec())
    assert r.reason.startswith("collision") and "legs" in r.reason


def test_every_clamped_cycle_is_reachable(limiter):
    for p in PATTERNS.values():
        spec = _spec(p, duty=p.duty, period=p.period)
        for twist in [(0.3, 0, 0), (0, -0.3, 0), (0.2, 0.2, 0.5), (0, 0, -2.0)]:
            r = limiter.limit(twist, spec)
            feet, *_ = cycle_feet(NEUTRAL, r.twist, spec)
            kinematics.joints_from_feet_body(feet)  # raises if one is unreachable


# -------------------------------------------------------------------------- scheduler
def test_scheduler_start_lifts_the_first_beat_now():
    s = LegScheduler(TRIPOD, 0.5, 0.8)
    s.start(0.0)
    assert sorted(s.due_liftoffs()) == sorted(TRIPODS[0])
    w = LegScheduler(WAVE, 5 / 6, 2.4)
    w.start(0.0)
    assert w.due_liftoffs() == [WAVE_ORDER[0]]


def test_early_touchdown_keeps_the_beat():
    s = LegScheduler(TRIPOD, 0.5, 1.0)
    s.start(0.0)
    for i in TRIPODS[0]:
        s.liftoff(i, 0.0)
    s.advance(0.3)
    s.touchdown(0, 0.3)  # landed early on its switch
    s.advance(0.3)
    for i in TRIPODS[0][1:]:
        s.touchdown(i, 0.5)
    # same next liftoff for the early leg as for its tripod: one cycle after the first
    assert s.next_lift[0] == pytest.approx(s.next_lift[TRIPODS[0][1]])


def test_best_shift_keeps_stances_near_nominal():
    s = LegScheduler(TRIPOD, 0.5, 0.8)
    s.start(0.0)
    t = 0.0
    for _ in range(60):  # walk the tripod schedule for a while
        t += 0.02
        s.advance(0.02)
        for i in s.due_touchdowns(t):
            s.touchdown(i, t)
        for i in s.due_liftoffs():
            if not any(s.swing[j] for j in range(6) if j != i and (i, j) in NEIGHBOURS):
                s.liftoff(i, t)
    shift = s.best_shift(RIPPLE, 2 / 3, 1.2, t)
    assert 0.0 <= shift < 1.0
    assert s.set_pattern(RIPPLE, 2 / 3, 1.2, t) and s.transitioning


# ---------------------------------------------------------------------- posture etc.
def test_leveling_rates_and_terrain_plane():
    lv = Leveler()
    lv.update(0.02, (0.0, math.radians(10)))
    d_pitch, d_roll = lv.rates(True, 2.0)
    assert d_pitch > 0 and d_roll == 0
    assert lv.rates(False, 2.0) is None
    ter = Terrain()
    feet = NEUTRAL.copy()
    stance = np.ones(6, bool)
    for _ in range(200):  # a nose-down body: the front feet go down, the rear up
        ter.update(0.02, feet, stance, None, (0.2, 0.0), 2.0, math.radians(12))
    assert ter.dz[0] < 0 < ter.dz[2]
    assert abs(ter.plane[0]) < 1e-3  # the offset under the body went into the height
    assert ter.plane[1] == pytest.approx(-math.tan(math.radians(12)), rel=1e-6)  # capped


def test_heading_hold_counters_drift_and_learns_the_gyro_bias():
    hh = HeadingHold()
    for _ in range(200):
        hh.update(0.02, 0.005, 0.0, stepping=False, enabled=True, gain=1.5)
    assert hh.bias == pytest.approx(0.005, abs=1e-4)
    corr = 0.0
    for _ in range(50):  # walking, the body turns left by itself
        corr = hh.update(0.02, 0.005 + 0.1, 0.0, stepping=True, enabled=True, gain=1.5)
    assert corr < 0


def test_heading_hold_learns_the_bias_walking_from_the_first_tick():
    # never stood: the bias comes from the gyro minus the stance feet's yaw rate
    hh, legs = HeadingHold(), LegYawRate()
    rng = np.random.default_rng(4)
    feet, true_rate, bias = NEUTRAL.copy(), 0.02, 0.005
    for _ in range(1500):
        feet = carry(feet, (0.05, 0.0, true_rate), 0.02)  # the body turns at true_rate
        rate = legs.update(0.02, feet, np.ones(6, bool))
        gyro = true_rate + bias + rng.normal(0.0, 0.003)
        hh.update(0.02, gyro, true_rate, stepping=True, enabled=True, gain=1.5, leg_rate=rate)
    assert rate == pytest.approx(true_rate, abs=1e-9)
    assert hh.bias == pytest.approx(bias, abs=5e-4)
    # fewer than three feet down at both readings: no rate
    assert legs.update(0.02, feet, np.array([1, 1, 0, 0, 0, 0], bool)) is None
    # a standstill's readings weigh 20 times a walking pair's (the fit's scale stays at
    # its prior 1 without turns, so the bias is the weighted mean of gyro minus feet)
    hh2 = HeadingHold()
    for _ in range(50):
        hh2.update(0.02, 0.005, 0.0, stepping=False, enabled=True, gain=1.5)
    for _ in range(50):
        hh2.update(0.02, 0.005, 0.0, stepping=True, enabled=True, gain=1.5, leg_rate=0.02)
    assert hh2.bias == pytest.approx(0.005 - 0.02 * 2.5 / 52.5, abs=2e-4)


def _slipping_walk(hh, legs, rng, feet, bias, seconds, turn, slip=0.01):
    """Walk at 0.1 m/s turning at turn(t) rad/s, the stance feet reading the turn `slip`
    short (they slip as the body turns, as the sim's feet do by ~1 %)."""
    for k in range(int(round(seconds / 0.02))):
        rate = turn(k * 0.02)
        feet = carry(feet, (0.1, 0.0, (1.0 - slip) * rate), 0.02)
        leg = legs.update(0.02, feet, np.ones(6, bool))
        gyro = rate + bias + rng.normal(0.0, 0.003)
        hh.update(0.02, gyro, rate, stepping=True, enabled=False, gain=1.5, leg_rate=leg)
    return feet


def test_heading_hold_bias_is_not_the_slip_of_the_last_turns():
    # a slalom that turns right more than left (0.6 rad/s: 4 s right, 2 s left, 2 s
    # straight between): gyro minus the feet is the bias plus 1 % of the mean turn, which
    # the mean of that difference learnt as bias (1.2 mrad/s off here); the fit of the
    # feet against the gyro takes the slip as its scale and leaves the bias
    def turn(t):
        t = t % 10.0
        return -0.6 if t < 4.0 else 0.6 if 6.0 <= t < 8.0 else 0.0

    hh, legs, rng = HeadingHold(), LegYawRate(), np.random.default_rng(7)
    _slipping_walk(hh, legs, rng, NEUTRAL.copy(), 0.005, 60.0, turn)
    assert hh.bias == pytest.approx(0.005, abs=1.5e-4)
    # the same from the first tick after a standstill of a few ticks
    hh, legs = HeadingHold(), LegYawRate()
    for _ in range(2):
        hh.update(0.02, 0.005, 0.0, stepping=False, enabled=False, gain=1.5, leg_rate=None)
    _slipping_walk(hh, legs, rng, NEUTRAL.copy(), 0.005, 40.0, turn)
    assert hh.bias == pytest.approx(0.005, abs=1.5e-4)


def test_heading_hold_standstill_counts_the_feet_once_it_is_long_enough():
    # standing, the body settles and turns a little (-1.5 mrad/s, the feet see it); the
    # feet's rate of one tick scatters by ~0.02 rad/s (the pots differentiated)
    def stand(hh, legs, rng, seconds, settle):
        feet, rates = NEUTRAL.copy(), []
        for _ in range(int(round(seconds / 0.02))):
            noisy = feet + rng.normal(0.0, 1.5e-4, feet.shape)  # the pots, ~0.15 mm
            leg = legs.update(0.02, noisy, np.ones(6, bool))
            rates += [] if leg is None else [leg]
            feet = carry(feet, (0.0, 0.0, settle), 0.02)
            gyro = settle + 0.005 + rng.normal(0.0, 0.003)
            hh.update(0.02, gyro, 0.0, stepping=False, enabled=True, gain=1.5, leg_rate=leg)
        return np.std(rates)

    rng = np.random.default_rng(3)
    hh, legs = HeadingHold(), LegYawRate()
    scatter = stand(hh, legs, rng, 3.0, -0.0015)
    assert scatter > 5e-3  # one tick's rate is far noisier than the settling turn
    assert hh.bias == pytest.approx(0.005, abs=3e-4)  # the gyro alone: 0.0035
    # two ticks' standstill (a walk commanded at once): the feet's noise stays out
    for seed in range(10):
        hh, legs = HeadingHold(), LegYawRate()
        stand(hh, legs, np.random.default_rng(seed), 0.06, 0.0)
        assert hh.bias == pytest.approx(0.005, abs=4e-3)  # the gyro's two readings
        assert hh.fit.bias() == pytest.approx(hh.bias, abs=1e-12)


def test_heading_hold_integral_removes_a_steady_turn():
    # the gait turns the body by itself at 0.01 rad/s; proportional alone would leave
    # 0.01 / 1.5 rad of error, the integral takes it to zero
    hh, corr = HeadingHold(), 0.0
    hh.update(0.02, 0.0, 0.0, stepping=False, enabled=True, gain=1.5)  # bias 0
    for _ in range(1500):
        corr = hh.update(0.02, 0.01 + corr, 0.0, stepping=True, enabled=True, gain=1.5)
    assert abs(hh.yaw) < 2e-4 and corr == pytest.approx(-0.01, abs=2e-4)


def test_odometry_from_stance_feet():
    od = Odometry()
    feet = NEUTRAL.copy()
    stance = np.ones(6, bool)
    for _ in range(50):
        od.update(0.02, feet, stance, (0, 0, 0))
        feet = carry(feet, (0.1, 0.0, 0.2), 0.02)
    assert od.x == pytest.approx(0.1 * 0.98, abs=0.01) and od.yaw == pytest.approx(0.196, abs=1e-3)


def test_settings_validation():
    eng = GaitEngine()
    with pytest.raises(ConfigError, match="tripod_duty"):
        eng.update({"tripod_duty": 0.3})
    with pytest.raises(ConfigError, match="body_height"):
        eng.update({"body_height": 0.099, "sit_height": 0.06} | {"body_height": 0.2})
    with pytest.raises(ConfigError, match="unknown key"):
        eng.update({"gallop": 1})
    assert eng.update({"step_height": 0.02, "wave_period": 3.0}).wave_period == 3.0
    assert GaitSettings().rate_hz >= 50
    assert 0.03 < max_lift(0.073).min() < 0.04


@pytest.mark.parametrize("gait, period", [("ripple", 1.05), ("ripple", 1.33), ("tripod", 0.7)])
def test_a_step_the_servos_cannot_follow_is_lowered_not_a_standstill(gait, period):
    """A step raised past what the servos follow in the pattern's swing time (the strategy
    raises it on rough ground) is lowered to what they can: the limiter is left walkable
    commands instead of none, 'even standing still'."""
    from ragno.gait import GaitEngine, GaitSettings

    s = GaitSettings(gait=gait, step_height=0.045, ripple_period=period, tripod_period=period)
    eng = GaitEngine(s)
    lift = min(eng.lift_heights())
    assert 0.01 < lift < 0.045
    assert eng.limiter.limit((0.0, 0.0, 0.0), eng._spec()).standing_ok
    assert eng.limiter.limit((0.05, 0.0, 0.0), eng._spec()).scale > 0
    # a step they can follow is kept to the bit
    assert GaitEngine(GaitSettings(gait=gait, step_height=0.015)).lift_heights() == (0.015,) * 6
