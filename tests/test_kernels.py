"""The compiled kernels (ragno.robot.kernels) give the very bits of the numpy/Python paths."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ragno.robot import kernels
from ragno.robot import kinematics as kin
from ragno.robot import stability as st
from ragno.robot.geometry import neutral_stance

KERNELS = {"import_numba", "polygon_margins", "leg_ik", "leg_figures", "cycle_feet", "scan"}
KERNELS |= {"guard"}


def _reference(monkeypatch, point, feet, contact):
    with monkeypatch.context() as m:
        m.setattr(kernels, "ready", False)
        return st.polygon_margin(point, feet, contact)


def _same_bits(a, b) -> bool:
    """Bit for bit, but for the sign of a zero margin (a point exactly on an edge): numpy's
    min picks either of 0.0 and -0.0, and nothing downstream tells them apart."""
    a, b = np.asarray(a, dtype=float) + 0.0, np.asarray(b, dtype=float) + 0.0
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


@pytest.fixture(autouse=True)
def _loaded():
    assert kernels.AVAILABLE, "numba missing: pip install -r requirements-dev.txt (or .[fast])"
    kernels.first_call_s()
    assert kernels.ready


def test_kernels_come_in_only_when_asked(monkeypatch):
    # a process that never warms them up takes the numpy paths (and never imports numba)
    monkeypatch.setattr(kernels, "ready", False)
    calls = []
    monkeypatch.setattr(kernels, "polygon_margins", lambda *a: calls.append(a))
    st.polygon_margin(np.zeros(2), neutral_stance())
    assert not calls


def test_warm_up_on_a_thread_reports_when_ready(monkeypatch):
    monkeypatch.setattr(kernels, "ready", False)
    got = []
    th = kernels.warm_up(got.append)
    th.join(120)
    assert kernels.ready and set(got[0]) == KERNELS


def _cases(rng, n_cases: int):
    """Poses as the gait makes them (the stance around the neutral points, CoM inside or
    out), and degenerate ones: feet on a coarse grid (collinear, repeated, a point on an
    edge or a vertex), few feet down, a NaN on a foot in the air, tiny and large scales."""
    base = neutral_stance()
    for k in range(n_cases):
        b = int(rng.integers(1, 60))
        scale = float(rng.choice([1e-6, 1e-3, 1.0, 30.0]))
        if k % 3 == 0:
            feet = np.round(rng.normal(0, 3, (b, 6, 3))) * 0.01 * scale  # on a grid
            point = np.round(rng.normal(0, 2, (b, 3))) * 0.01 * scale
        else:
            feet = (base + rng.normal(0, 0.02, (b, 6, 3))) * scale
            point = rng.normal(0, 0.05, (b, 3)) * scale
        contact = rng.random((b, 6)) < rng.choice([0.4, 0.7, 1.0])
        if k % 5 == 0:
            feet[~contact] = np.nan  # a swing leg's failed IK
        if k % 4 == 0:
            contact[:] = contact[0]  # one contact set for all (the guard's look-ahead)
        yield point, feet, contact


def test_polygon_margin_kernel_matches_the_numpy_path(monkeypatch):
    rng = np.random.default_rng(15)
    for point, feet, contact in _cases(rng, 400):
        ref = _reference(monkeypatch, point, feet, contact)
        got = st.polygon_margin(point, feet, contact)
        assert _same_bits(got, ref), (point, feet, contact, got, ref)
        # one pose as the guard asks, and a point broadcast over a batch
        ref1 = _reference(monkeypatch, point[0], feet[0], contact[0])
        assert _same_bits(st.polygon_margin(point[0], feet[0], contact[0]), ref1)
        refb = _reference(monkeypatch, point[0, :2], feet, contact[0])
        assert _same_bits(st.polygon_margin(point[0, :2], feet, contact[0]), refb)


def test_polygon_margin_kernel_on_the_edge_cases(monkeypatch):
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2], [1, 1], [1, 1]], dtype=float)
    line = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [4, 0], [5, 0]], dtype=float)
    same = np.zeros((6, 2))
    for feet in (square, line, same):
        for p in ([1, 1], [0, 0], [2, 1], [1, 0], [3, 3], [-1, 0.5], [1, 0.2]):
            for c in (None, [1, 1, 0, 0, 0, 0], [1, 1, 1, 0, 0, 0], [1] * 6):
                c = None if c is None else np.array(c, bool)
                ref = _reference(monkeypatch, p, feet, c)
                assert _same_bits(st.polygon_margin(p, feet, c), ref), (feet, p, c)


def test_polygon_margin_with_a_nan_point_falls_back(monkeypatch):
    feet = neutral_stance()
    point = np.array([np.nan, 0.0, 0.0])
    down = np.ones((1, 6), bool)
    assert kernels.polygon_margins(point[None, :2], feet[None, :, :2], down) is None
    ref = _reference(monkeypatch, point, feet, None)
    assert _same_bits(st.polygon_margin(point, feet), ref)


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((2, 6, 3))])
def test_polygon_margin_shapes_the_kernel_cannot_take_go_the_numpy_way(monkeypatch, bad):
    # feet without a (n, 2+) shape: the numpy path raises or answers as before
    try:
        ref = _reference(monkeypatch, np.zeros(2), bad, None)
    except Exception as exc:  # noqa: BLE001 - whichever error, the same one
        with pytest.raises(type(exc)):
            st.polygon_margin(np.zeros(2), bad, None)
    else:
        assert _same_bits(st.polygon_margin(np.zeros(2), bad, None), ref)


def test_the_cache_is_current_once_loaded_and_not_for_a_moved_kernel(monkeypatch):
    # the gait's warm-up compiles a stale cache in a child process (compiling holds the
    # GIL for seconds: a lockstep tick would wait past the sim's timeout)
    kernels.first_call_s()
    assert kernels.cache_current()
    moved = dict(kernels._KERNELS, _scan=lambda: None)  # another first line: no index there
    monkeypatch.setattr(kernels, "_KERNELS", moved)
    assert not kernels.cache_current()


def test_a_fresh_process_loading_the_kernels_leaves_the_cache_current():
    """`first_call_s` calls every kernel the cache test looks for (a process of its own:
    in this one others may have been compiled by earlier tests)."""
    code = "from ragno.robot import kernels; kernels.first_call_s(); print(kernels.cache_current())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True", out.stderr


def test_first_call_reports_each_kernel():
    took = kernels.first_call_s()
    assert set(took) == KERNELS
    assert all(s >= 0 for s in took.values())


def _ik_reference(monkeypatch, feet):
    with monkeypatch.context() as m:
        m.setattr(kernels, "ready", False)
        return kin.joints_from_feet_body(feet, raise_on_error=False)


def test_leg_ik_kernel_matches_the_numpy_path(monkeypatch):
    """Random foot points over the whole workspace and past it: inside reach, beyond it,
    too close, in the dead zone, at the joint limits (where the second hip-yaw branch
    answers), and a NaN."""
    rng = np.random.default_rng(12)
    base = neutral_stance()
    for k in range(300):
        n = int(rng.integers(1, 80))
        spread = float(rng.choice([0.01, 0.05, 0.12, 0.3]))
        feet = base + rng.normal(0, spread, (n, 6, 3))
        if k % 3 == 0:
            feet[:, :, :2] *= rng.uniform(0, 1.2, (n, 6, 1))  # pulled in to the hip
        if k % 7 == 0:
            feet[0, int(rng.integers(6)), int(rng.integers(3))] = np.nan
        q_ref, ok_ref = _ik_reference(monkeypatch, feet)
        q, ok = kin.joints_from_feet_body(feet, raise_on_error=False)
        assert np.array_equal(ok, ok_ref)
        assert _same_bits(q, q_ref) or np.array_equal(q, q_ref, equal_nan=True), k
        assert np.array_equal(np.isnan(q), np.isnan(q_ref))
    assert (~ok_ref).any()  # the last batches did reach past the limits


def test_leg_ik_kernel_at_the_joint_limits(monkeypatch):
    """Feet placed by FK from joints on and just past every limit, both hip-yaw branches."""
    lim = kin.JOINT_LIMITS_18.reshape(6, 3, 2)
    rng = np.random.default_rng(3)
    for k in range(60):
        q = rng.uniform(lim[..., 0], lim[..., 1])
        j = int(rng.integers(3))
        q[:, j] = lim[:, j, int(rng.integers(2))] + rng.choice([-1e-9, 0.0, 1e-9, 1e-3])
        feet = kin.feet_body(q.reshape(18))
        q_ref, ok_ref = _ik_reference(monkeypatch, feet)
        got, ok = kin.joints_from_feet_body(feet, raise_on_error=False)
        assert np.array_equal(ok, ok_ref) and _same_bits(got, q_ref), k


def test_leg_ik_kernel_raises_the_same_error():
    feet = neutral_stance().copy()
    feet[2] = [0.0, 0.0, 0.0]  # inside the dead zone / too close
    with pytest.raises(kin.UnreachableError, match="leg"):
        kin.joints_from_feet_body(feet)


def test_leg_clearance_and_com_kernel_match_the_numpy_paths(monkeypatch):
    """Joint angles around the stance and far from it (legs crossing: negative clearance),
    in batches of every shape the limiter and the guard ask for."""
    rng = np.random.default_rng(15)
    q0 = kin.standing_joints()
    for k in range(60):
        shape = [(18,), (5, 18), (3, 48, 18)][k % 3]
        q = q0 + rng.normal(0, float(rng.choice([0.05, 0.3, 1.0])), shape)
        with monkeypatch.context() as m:
            m.setattr(kernels, "ready", False)
            ref = st.adjacent_leg_clearance(q), st.center_of_mass(q)
        got = st.adjacent_leg_clearance(q), st.center_of_mass(q), *st.clearance_and_com(q)
        for a, b in zip(ref * 2, got, strict=True):
            assert a.shape == b.shape and np.array_equal(a, b), k
    q[0, 0, 0] = np.nan  # the numpy path's NaN rules: not repeated in the kernel
    with monkeypatch.context() as m:
        m.setattr(kernels, "ready", False)
        ref = st.adjacent_leg_clearance(q), st.center_of_mass(q)
    for a, b in zip(ref, st.clearance_and_com(q), strict=True):
        assert np.array_equal(a, b, equal_nan=True) and np.isnan(a).any()


def test_cycle_feet_kernel_matches_the_numpy_path(monkeypatch):
    from ragno.gait import GaitEngine, GaitSettings
    from ragno.gait.stride import COARSE, CycleSpec, cycle_feet

    rng = np.random.default_rng(16)
    for gait in ("tripod", "ripple", "wave"):
        base = GaitEngine(GaitSettings(gait=gait))._spec()
        for _ in range(10):
            spec = CycleSpec(
                base.pattern,
                base.duty,
                base.period * rng.uniform(0.7, 1.5),
                base.step_height * rng.uniform(0.0, 1.3),
                base.stance_z + rng.uniform(-0.01, 0.01),
                base.stride_max,
                tuple(rng.uniform(-0.1, 0.1, 2)),
            )
            tw = rng.uniform(-0.3, 0.3, 3) * [1.0, 0.5, 2.0]
            for twists in (COARSE[:, None] * tw, np.zeros((1, 3)), tw[None]):
                with monkeypatch.context() as m:
                    m.setattr(kernels, "ready", False)
                    ref = cycle_feet(neutral_stance(), twists, spec)
                got = cycle_feet(neutral_stance(), twists, spec)
                for a, b in zip(ref, got, strict=True):
                    assert a.shape == b.shape and np.array_equal(a, b)


def _random_specs(rng, n: int):
    """Limiter specs as the engine makes them, and others: each gait, periods, step
    heights, stance heights, support planes and attitudes around them."""
    from ragno.gait import GaitEngine, GaitSettings
    from ragno.gait.stride import CycleSpec

    for k in range(n):
        base = GaitEngine(GaitSettings(gait=("tripod", "ripple", "wave")[k % 3]))._spec()
        tilt = np.radians(rng.uniform(-12, 12, 2)) if k % 4 else np.zeros(2)
        rot = tuple(map(tuple, kin.rpy_matrix([*tilt, 0.0])))
        yield CycleSpec(
            base.pattern,
            base.duty,
            base.period * rng.uniform(0.8, 1.3),
            base.step_height * rng.uniform(0.5, 1.2),
            base.stance_z + rng.uniform(-0.01, 0.01),
            base.stride_max,
            tuple(rng.uniform(-0.1, 0.1, 2)) if k % 5 else (0.0, 0.0),
            rot,
        )


def test_the_stride_limiter_gives_the_same_limits_with_and_without_kernels(monkeypatch):
    """`limit` (its compiled scan checks only what it reads) on random commands and specs:
    the same scale, twist, reason, margin and stride to the bit."""
    from ragno.gait.stride import StrideLimiter

    rng = np.random.default_rng(17)
    reasons = set()
    clamped = 0
    for spec in _random_specs(rng, 60):
        for _ in range(4):
            tw = rng.uniform(-0.3, 0.3, 3) * [1.0, 0.3, 1.5]
            with monkeypatch.context() as m:
                m.setattr(kernels, "ready", False)
                ref = StrideLimiter(neutral_stance()).limit(tw, spec)
            got = StrideLimiter(neutral_stance()).limit(tw, spec)
            assert got == ref, (spec, tw)
            clamped += ref.scale < 1
            reasons.add(ref.reason.split(":")[0])
    assert 20 < clamped < 220  # clamped and not
    assert {"", "reach", "stride", "servo speed"} <= reasons, reasons


def test_the_stride_limiters_figures_are_the_same_with_and_without_kernels(monkeypatch):
    """`evaluate` of every candidate (not `first`): each figure to the bit."""
    from ragno.gait.stride import COARSE, StrideLimiter

    rng = np.random.default_rng(18)
    for spec in _random_specs(rng, 12):
        tw = COARSE[:, None] * (rng.uniform(-0.3, 0.3, 3) * [1.0, 0.3, 1.5])
        with monkeypatch.context() as m:
            m.setattr(kernels, "ready", False)
            ref = StrideLimiter(neutral_stance()).evaluate(tw, spec)
        got = StrideLimiter(neutral_stance()).evaluate(tw, spec)
        assert set(got) == set(ref)
        for key, a in ref.items():
            b = got[key]
            assert a.shape == b.shape and (_same_bits(a, b) or np.array_equal(a, b)), key


def test_the_guard_gives_the_same_margins_and_speeds_with_and_without_kernels(monkeypatch):
    """`guard.margin` of one pose and `guard.governor` (its look-ahead compiled) on stance
    feet around the neutral points, tilted, with twists that pass and that it slows,
    some feet out of reach: the same bits, the same reason."""
    from ragno.gait import guard

    rng = np.random.default_rng(19)
    base = neutral_stance()
    com = st.center_of_mass(kin.standing_joints())
    slowed = 0
    for k in range(300):
        feet = base + rng.normal(0, float(rng.choice([0.005, 0.02, 0.05])), (6, 3))
        stance = rng.random(6) < rng.choice([0.5, 0.8, 1.0])
        rot = kin.rpy_matrix([*np.radians(rng.uniform(-10, 10, 2)), 0.0])
        com_l = (com + rng.normal(0, 0.02, 3)) @ rot.T
        twist = rng.uniform(-0.4, 0.4, 3) * [1.0, 0.5, 2.0] * (k % 7 != 0)
        to_lift = np.where(rng.random(6) < 0.3, np.inf, rng.uniform(-0.05, 0.3, 6))
        args = (feet, stance, twist, to_lift, 0.02, com_l, rot, float(rng.uniform(0, 0.03)))
        with monkeypatch.context() as m:
            m.setattr(kernels, "ready", False)
            ref = guard.margin(feet, stance, com_l, rot), guard.governor(*args)
        got = guard.margin(feet, stance, com_l, rot), guard.governor(*args)
        assert _same_bits(got[0], ref[0]) and got[1] == ref[1], k
        slowed += ref[1][0] < 1.0
    assert 10 < slowed < 290  # the full speed passes and fails


def test_the_compiled_scans_memo_gives_the_limits_of_a_fresh_limiter(monkeypatch):
    """One limiter (its scan's attitude-free memo kept) asked the same commands under
    attitudes and postures that come back, as the engine's creep does: every limit the
    bits of a fresh limiter's numpy path."""
    from dataclasses import replace

    from ragno.gait.stride import StrideLimiter

    rng = np.random.default_rng(20)
    kept = StrideLimiter(neutral_stance())
    specs = list(_random_specs(rng, 6))
    tws = [rng.uniform(-0.3, 0.3, 3) * [1.0, 0.3, 1.5] for _ in range(3)]
    for k in range(90):
        spec, tw = specs[k % 4], tws[k % 3]
        tilt = np.radians(rng.choice([-6.0, 0.0, 4.0], 2))
        spec = replace(spec, rot_lb=tuple(map(tuple, kin.rpy_matrix([*tilt, 0.0]))))
        with monkeypatch.context() as m:
            m.setattr(kernels, "ready", False)
            ref = StrideLimiter(neutral_stance()).limit(tw, spec)
        kept._cache.clear()  # the limits' own cache would answer repeats
        assert kept.limit(tw, spec) == ref, k
    assert kept._memos  # the memo was used
