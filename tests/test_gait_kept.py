"""What the gait engine keeps between ticks is what it would compute afresh, to the bit:
the stride limiter's spec and the step heights (kept while their rounded figures stay
in their cells), the compiled CoM of one pose, the switch readings' swing progress."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ragno.gait import GaitEngine, GaitSettings
from ragno.gait.floats import rounding_cell as _cell
from ragno.gait.readings import SwitchReadings
from ragno.gait.tick_command import SPEC_DECIMALS, _tilt_step_of
from ragno.robot import kernels, kinematics, stability


def _bits(v) -> bytes:
    return np.asarray(v, dtype=float).tobytes()


def test_a_value_inside_its_cell_rounds_as_the_value_it_was_made_from():
    rng = np.random.default_rng(31)
    half = 0.5 * 10.0**-SPEC_DECIMALS
    xs = [*rng.normal(0, 0.05, 4000), *(rng.integers(-100, 100, 500) * 1e-3), 0.0, -0.0]
    for x in xs:
        r = round(float(x), SPEC_DECIMALS)
        lo, hi = _cell(r, half)
        for y in rng.uniform(lo, hi, 20).tolist() + [lo + 1e-12, hi - 1e-12]:
            if lo < y < hi:
                assert _bits(round(y, SPEC_DECIMALS)) == _bits(r), (x, y)
        t = _tilt_step_of(float(x) * 400)
        lo, hi = _cell(t, 0.5)
        for y in rng.uniform(lo, hi, 20).tolist():
            if lo < y < hi:
                assert _bits(_tilt_step_of(y)) == _bits(t), (x, y)
    # a zero's cell is on its own side (rounding keeps the sign); no cell for inf, NaN
    assert _cell(0.0, half)[0] == 0.0 and _cell(-0.0, half)[1] == 0.0
    lo, hi = _cell(math.inf, 0.5)
    assert not lo < math.inf < hi and not lo < 1.0 < hi


def _creeping_engine(gait: str, seed: int):
    """An engine standing, its posture then moved tick by tick as rough ground moves it:
    the height, sag, support plane and tilt creeping, now and then jumping."""
    rng = np.random.default_rng(seed)
    eng = GaitEngine(GaitSettings(gait=gait))
    eng.step(0.0, None)
    eng.reset()
    for k in range(400):
        jump = rng.random() < 0.05
        eng.height.h += rng.normal(0, 0.003 if jump else 0.0002)
        eng.sag = max(0.0, eng.sag + rng.normal(0, 0.0002))
        eng.terrain.plane = eng.terrain.plane + rng.normal(0, 0.004 if jump else 0.0003, 3)
        eng.level.tilt = eng.level.tilt + rng.normal(0, 0.02 if jump else 0.001, 2)
        if k % 97 == 5:
            eng.terrain.plane[1:] = (0.0, -0.0) if k % 2 else (-1e-9, 1e-9)  # zeros, signs
        yield eng


def _figures(spec) -> list[float]:
    """A spec's rounded figures (their zeros' signs too)."""
    return [spec.step_height, spec.stance_z, *spec.slope, *np.ravel(spec.rot_lb)]


@pytest.mark.parametrize("gait", ["tripod", "wave"])
def test_the_kept_limiter_spec_and_step_heights_are_the_fresh_ones(gait):
    kept_specs = kept_lifts = 0
    for eng in _creeping_engine(gait, 32 if gait == "tripod" else 33):
        before = eng._spec_kept
        spec = eng._spec()
        kept_specs += before is not None and spec is before[2]
        lifts_before = eng._lifts
        lifts = eng.lift_heights()
        kept_lifts += lifts is lifts_before
        eng._spec_kept = eng._lifts_kept = eng._lifts_key = None  # afresh
        assert eng.lift_heights() == lifts
        fresh = eng._spec()
        assert fresh == spec and _bits(_figures(fresh)) == _bits(_figures(spec))
    assert 50 < kept_specs < 390 and kept_lifts > 50  # kept, and not always


def test_the_compiled_com_of_one_pose_is_the_numpy_paths(monkeypatch):
    kernels.first_call_s()
    rng = np.random.default_rng(34)
    q0 = kinematics.standing_joints()
    for _ in range(500):
        q = q0 + rng.normal(0, 0.4, 18)
        got = stability.center_of_mass(q)
        with monkeypatch.context() as m:
            m.setattr(kernels, "ready", False)
            ref = stability.center_of_mass(q)
        assert _bits(got) == _bits(ref)
    q = q0.copy()
    q[4] = np.nan  # not finite: the numpy path's NaN rules
    with monkeypatch.context() as m:
        m.setattr(kernels, "ready", False)
        ref = stability.center_of_mass(q)
    assert _bits(stability.center_of_mass(q)) == _bits(ref)


def test_the_swing_progress_of_a_reading_is_numpys():
    rng = np.random.default_rng(35)
    for _ in range(300):
        t_lift = rng.uniform(0, 1, 6)
        t_td = t_lift + rng.choice([0.0, -0.1, 0.3, np.nan], 6) * rng.random(6)
        tv = float(rng.uniform(0, 1.5))
        r = SwitchReadings()
        r.view = (tv, rng.random(6) < 0.5, t_lift, t_td, True)
        _, _, u, to_td = r.new_swing_progress()
        span = t_td - t_lift
        with np.errstate(invalid="ignore", divide="ignore"):
            ref = np.where(
                span > 0, np.clip((tv - t_lift) / np.where(span > 0, span, 1.0), 0, 1), 1.0
            )
        assert _bits(u) == _bits(ref) and _bits(to_td) == _bits(t_td - tv)


def test_the_level_rotation_in_floats_is_rpy_matrixs():
    rng = np.random.default_rng(36)
    tilts = [*rng.normal(0, 0.3, (3000, 2)), (0.0, -0.0), (-0.0, 0.0), (1e-300, -1e-300)]
    for roll, pitch in tilts:
        ref = kinematics.rpy_matrix(np.array([roll, pitch, 0.0]))
        assert kinematics.rpy_matrix_one(float(roll), float(pitch), 0.0).tobytes() == ref.tobytes()


def test_the_compiled_fk_of_one_pose_is_the_numpy_paths(monkeypatch):
    kernels.first_call_s()
    rng = np.random.default_rng(37)
    q0 = kinematics.standing_joints()
    for k in range(500):
        q = q0 + rng.normal(0, 0.5, 18)
        if k % 50 == 0:
            q[k % 18] = np.nan  # not finite: the numpy path
        got = kinematics.feet_body(q)
        with monkeypatch.context() as m:
            m.setattr(kernels, "ready", False)
            ref = kinematics.feet_body(q)
        assert _bits(got) == _bits(ref)


def test_a_dropped_scan_memo_reused_gives_a_fresh_limiters_limits(monkeypatch):
    """The compiled scan's memos kept two at a time, so that each new posture reuses a
    dropped one's arrays: every limit the bits of a fresh limiter's numpy path."""
    from ragno.gait import stride
    from ragno.robot.geometry import neutral_stance

    kernels.first_call_s()
    monkeypatch.setattr(stride, "MEMOS_KEPT", 2)
    base = GaitEngine(GaitSettings(gait="wave"))._spec()
    kept = stride.StrideLimiter(neutral_stance())
    reused = []
    fresh_memo = kernels.scan_memo

    def scan_memo(ns, kn, reuse=None):
        memo = fresh_memo(ns, kn, reuse)
        reused.append(memo is reuse)
        return memo

    monkeypatch.setattr(kernels, "scan_memo", scan_memo)
    for k in range(60):
        spec = stride.CycleSpec(
            base.pattern,
            base.duty,
            base.period,
            base.step_height,
            base.stance_z + 0.002 * (k % 5),
            base.stride_max,
            (0.01 * (k % 3), 0.0),
            base.rot_lb,
        )
        tw = np.array([0.3, 0.05, 0.4]) * (1.0 + 0.3 * (k % 4))
        with monkeypatch.context() as m:
            m.setattr(kernels, "ready", False)
            ref = stride.StrideLimiter(neutral_stance()).limit(tw, spec)
        assert kept.limit(tw, spec) == ref, k
    assert sum(reused) > 10
