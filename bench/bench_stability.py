"""Per-call times of the geometry hot paths (stability, kinematics) against their previous versions.

    python bench/bench_stability.py [--json] [--repeat N] [--ticks N]

The previous implementations are kept below (the `ref_*` functions, verbatim but for
the names) as the reference: every figure is measured against them in the same run,
on the same inputs, and every result is checked against theirs: bit for bit the same,
or (leg points, centre of mass and what uses them: closed form instead of 4x4 matrix
products) the largest difference, which must stay below 1e-12.
Two workloads, the two ways the gait calls these functions:

* tick: one pose (or the few the stability guard looks ahead to), every 20 ms tick;
* batch: 576 poses (12 candidate scales x 48 cycle samples), what
  `ragno.gait.stride.StrideLimiter.evaluate` checks for one command.

Then whole-gait figures with the reference functions patched in and out:
`StrideLimiter.evaluate` per call, and the engine's ms per tick on the kinematic walk
(`kinsim`, tripod at 0.16 m/s).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout
# The test harnesses (kinsim, scripted) live with the tests.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from ragno.robot import geometry as robot
from ragno.robot import (
    kinematics,
    stability,  # noqa: E402
)
from ragno.robot.geometry import (  # noqa: E402
    ADJACENT_LEGS,
    LEG_NAMES,
    ROBOT,
    SIDES,
    leg_index,
    link_inertial,
    stance_point_base,
)
from ragno.robot.kinematics import (  # noqa: E402
    JOINT_LIMITS,
    JOINT_LIMITS_18,
    L1,
    L2,
    L3,
    D,
    _describe,
    _sign,
    _wrap,
    body_transform,
    elbow_sign,
    mdh_table,
)

_IK_EPS = 1e-12


# ----------------------------------------------------------- reference: ragno/robot/geometry.py
def ref_leg_base_rotation(i):
    mount = ROBOT.legs[leg_index(i)]
    c, s = math.cos(mount.yaw), math.sin(mount.yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if mount.side == "left":
        return rz @ np.diag([1.0, -1.0, -1.0])
    return rz


def ref_leg_base_transform(i):
    t = np.eye(4)
    t[:3, :3] = ref_leg_base_rotation(i)
    t[:3, 3] = ROBOT.legs[leg_index(i)].position
    return t


def ref_leg_base_transforms():
    return np.stack([ref_leg_base_transform(i) for i in range(len(LEG_NAMES))])


def ref_neutral_stance():
    feet = []
    for i, mount in enumerate(ROBOT.legs):
        p = stance_point_base(mount.side)
        feet.append(ref_leg_base_rotation(i) @ p + np.asarray(mount.position))
    return np.array(feet)


# ------------------------------------------------------ reference: ragno/robot/kinematics.py
def ref_within_limits(q, tol=1e-9):
    q = np.asarray(q, dtype=float)
    lim = JOINT_LIMITS if q.shape[-1] == 3 else JOINT_LIMITS_18
    return np.all((q >= lim[:, 0] - tol) & (q <= lim[:, 1] + tol), axis=-1)


def ref_mdh_matrix(alpha, a, theta, d):
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    if abs(ca) < 1e-15:
        ca = 0.0
    if abs(sa) < 1e-15:
        sa = 0.0
    t = np.zeros(theta.shape + (4, 4))
    t[..., 0, 0], t[..., 0, 1], t[..., 0, 3] = ct, -st, a
    t[..., 1, 0], t[..., 1, 1], t[..., 1, 2], t[..., 1, 3] = st * ca, ct * ca, -sa, -sa * d
    t[..., 2, 0], t[..., 2, 1], t[..., 2, 2], t[..., 2, 3] = st * sa, ct * sa, ca, ca * d
    t[..., 3, 3] = 1.0
    return t


def ref_mdh_transforms(q, side, cumulative=False):
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 3:
        raise ValueError(f"q must have shape (..., 3), got {q.shape}")
    table = mdh_table(side)
    thetas = [q[..., 0], q[..., 1], q[..., 2], np.zeros(q.shape[:-1])]
    mats = [
        ref_mdh_matrix(al, a, th0 + th, d)
        for (al, a, th0, d), th in zip(table, thetas, strict=True)
    ]
    if cumulative:
        for k in range(1, 4):
            mats[k] = mats[k - 1] @ mats[k]
    return np.stack(mats, axis=-3)


def ref_leg_fk(q, side):
    q = np.asarray(q, dtype=float)
    s = _sign(side)
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    rho = L1 + L2 * np.cos(q2) + L3 * np.cos(q2 + q3)
    h = L2 * np.sin(q2) + L3 * np.sin(q2 + q3)
    c1, s1 = np.cos(q1), np.sin(q1)
    return np.stack([c1 * rho + s1 * D, s1 * rho - c1 * D, s * h], axis=-1)


def ref_leg_ik_batch(p, side, elbow="up", check_limits=True):
    p = np.asarray(p, dtype=float)
    s, es = _sign(side), elbow_sign(elbow)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    r2 = x * x + y * y
    dead = r2 < D * D
    e = np.sqrt(np.maximum(r2 - D * D, 0.0))
    q1 = np.arctan2(y, x) + np.arctan2(D, e)
    u = e - L1
    c2 = u * u + z * z
    cos3 = (c2 - L2 * L2 - L3 * L3) / (2 * L2 * L3)
    beyond = cos3 > 1 + _IK_EPS
    close = cos3 < -1 - _IK_EPS
    cos3 = np.clip(cos3, -1.0, 1.0)
    q3 = np.arctan2(es * np.sqrt(1.0 - cos3 * cos3), cos3)
    q2 = s * np.arctan2(z, u) + np.arctan2(L3 * np.sin(-q3), L3 * np.cos(q3) + L2)
    q = np.stack([_wrap(q1), _wrap(q2), q3], axis=-1)
    geom_bad = dead | beyond | close
    reason = np.where(dead, 1, np.where(beyond, 2, np.where(close, 3, 0)))
    if check_limits:
        lim_bad = ~ref_within_limits(q) & ~geom_bad
        reason = np.where(lim_bad, 4, reason)
    q = np.where(geom_bad[..., None], np.nan, q)
    return q, reason == 0, reason


_REF_BASES = ref_leg_base_transforms()
_REF_R, _REF_T = _REF_BASES[:, :3, :3], _REF_BASES[:, :3, 3]


def ref_feet_body(q18):
    q = np.asarray(q18, dtype=float)
    q = q.reshape(q.shape[:-1] + (6, 3))
    out = np.empty(q.shape)
    for i, side in enumerate(SIDES):
        out[..., i, :] = ref_leg_fk(q[..., i, :], side) @ _REF_R[i].T + _REF_T[i]
    return out


def ref_joints_from_feet_body(feet, elbow="up", raise_on_error=True):
    feet = np.asarray(feet, dtype=float)
    q = np.empty(feet.shape)
    ok = np.empty(feet.shape[:-1], dtype=bool)
    for i, side in enumerate(SIDES):
        p = (feet[..., i, :] - _REF_T[i]) @ _REF_R[i]
        qi, oki, reason = ref_leg_ik_batch(p, side, elbow)
        if raise_on_error and not np.all(oki):
            idx = np.argwhere(~np.atleast_1d(oki))[0]
            flat = np.ravel_multi_index(idx, np.atleast_1d(oki).shape)
            pp, qq = p.reshape(-1, 3)[flat], qi.reshape(-1, 3)[flat]
            err = _describe(pp, side, int(np.atleast_1d(reason).ravel()[flat]), qq, LEG_NAMES[i])
            fb = feet.reshape(-1, 6, 3)[flat, i]
            err.args = (f"{err.args[0]} (body frame ({fb[0]:.4f}, {fb[1]:.4f}, {fb[2]:.4f}) m)",)
            raise err
        q[..., i, :], ok[..., i] = qi, oki
    q18 = q.reshape(feet.shape[:-2] + (18,))
    return q18 if raise_on_error else (q18, ok)


# ------------------------------------------------------- reference: ragno/robot/stability.py
def ref_point_segment_distance(x, a, b):
    ab = b - a
    den = np.sum(ab * ab, axis=-1)
    t = np.clip(np.sum((x - a) * ab, axis=-1) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[..., None] * ab), axis=-1)


def ref_polygon_margin(point, feet, contact=None):
    x = np.asarray(point, dtype=float)[..., :2]
    f = np.asarray(feet, dtype=float)[..., :2]
    n = f.shape[-2]
    c = np.ones(f.shape[:-1], dtype=bool) if contact is None else np.asarray(contact, bool)
    c = np.broadcast_to(c, f.shape[:-1])
    shape = np.broadcast_shapes(x.shape[:-1], f.shape[:-2], c.shape[:-1])
    x = np.broadcast_to(x, shape + (2,))
    c = np.broadcast_to(c, shape + (n,))
    f = np.where(c[..., None], np.broadcast_to(f, shape + (n, 2)), 0.0)
    ii, jj = np.array([(i, j) for i in range(n) for j in range(n) if i != j]).T
    a, b = f[..., ii, :], f[..., jj, :]
    e = b - a
    length = np.linalg.norm(e, axis=-1)
    scale = max(float(np.max(np.abs(f), initial=0.0)), 1e-9)
    rel = f[..., None, :, :] - a[..., :, None, :]
    side = e[..., :, None, 0] * rel[..., 1] - e[..., :, None, 1] * rel[..., 0]
    left = (side >= -1e-12 * scale * scale) | ~c[..., None, :]
    edge = c[..., ii] & c[..., jj] & np.all(left, axis=-1) & (length > 1e-12 * scale)
    rx = x[..., None, :] - a
    line = (e[..., 0] * rx[..., 1] - e[..., 1] * rx[..., 0]) / np.where(edge, length, 1.0)
    inside_d = np.min(np.where(edge, line, np.inf), axis=-1)
    seg = ref_point_segment_distance(x[..., None, :], a, b)
    outside_d = np.min(np.where(edge, seg, np.inf), axis=-1)
    margin = np.where(inside_d >= 0, inside_d, -outside_d)
    ncontact = np.sum(c, axis=-1)
    margin = np.where(ncontact >= 3, margin, -np.inf)
    margin = np.where(np.isinf(inside_d) & (ncontact >= 3), -np.inf, margin)
    return margin


def ref_center_of_mass(q18, body_pose=None):
    q = np.asarray(q18, dtype=float)
    q = q.reshape(q.shape[:-1] + (6, 3))
    total = ROBOT.body.mass * np.asarray(ROBOT.body.com)
    mass = ROBOT.body.mass
    for i, side in enumerate(SIDES):
        t = _REF_BASES[i] @ ref_mdh_transforms(q[..., i, :], side, cumulative=True)
        for j in range(3):
            link = link_inertial(j, side)
            com = t[..., j, :3, :3] @ np.asarray(link.com) + t[..., j, :3, 3]
            total = total + link.mass * com
            mass += link.mass
    com = total / mass
    if body_pose is None:
        return com
    tb = body_transform(body_pose)
    return np.einsum("...ij,...j->...i", tb[..., :3, :3], com) + tb[..., :3, 3]


def ref_leg_points(q18):
    q = np.asarray(q18, dtype=float)
    q = q.reshape(q.shape[:-1] + (6, 3))
    out = np.empty(q.shape[:-1] + (4, 3))
    for i, side in enumerate(SIDES):
        t = _REF_BASES[i] @ ref_mdh_transforms(q[..., i, :], side, cumulative=True)
        out[..., i, :, :] = t[..., :, :3, 3]
    return out


def ref_segment_distance(p0, p1, q0, q1):
    p0, p1, q0, q1 = (np.asarray(v, dtype=float) for v in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.sum(d1 * d1, -1)
    e = np.sum(d2 * d2, -1)
    f = np.sum(d2 * r, -1)
    c = np.sum(d1 * r, -1)
    b = np.sum(d1 * d2, -1)
    tiny = 1e-18
    denom = a * e - b * b
    safe_a = np.where(a > tiny, a, 1.0)
    safe_e = np.where(e > tiny, e, 1.0)
    nonpar = denom > 1e-12 * a * e
    s = np.where(nonpar, (b * f - c * e) / np.where(nonpar, denom, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    t = (b * s + f) / safe_e
    t_c = np.clip(t, 0.0, 1.0)
    s = np.where((t < 0) | (t > 1), np.clip((b * t_c - c) / safe_a, 0.0, 1.0), s)
    t = t_c
    s = np.where(a <= tiny, 0.0, s)
    t = np.where(e <= tiny, 0.0, np.where(a <= tiny, np.clip(f / safe_e, 0.0, 1.0), t))
    s = np.where((e <= tiny) & (a > tiny), np.clip(-c / safe_a, 0.0, 1.0), s)
    cp = p0 + s[..., None] * d1
    cq = q0 + t[..., None] * d2
    return np.linalg.norm(cp - cq, axis=-1)


def ref_adjacent_leg_clearance(q18):
    pts = ref_leg_points(q18)
    rad = np.asarray(ROBOT.link_radius)
    out = []
    for la, lb in ADJACENT_LEGS:
        pa, pb = pts[..., la, :, :], pts[..., lb, :, :]
        ja, jb = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        ja, jb = ja.ravel(), jb.ravel()
        dist = ref_segment_distance(
            pa[..., ja, :], pa[..., ja + 1, :], pb[..., jb, :], pb[..., jb + 1, :]
        ) - (rad[ja] + rad[jb])
        out.append(np.min(dist, axis=-1))
    return np.stack(out, axis=-1)


def ref_stability_margin(body_pose, q18, contact=None):
    fb = ref_feet_body(q18)
    t = body_transform(body_pose)
    feet = np.einsum("...ij,...kj->...ki", t[..., :3, :3], fb) + t[..., None, :3, 3]
    return ref_polygon_margin(ref_center_of_mass(q18, body_pose), feet, contact)


# ---------------------------------------------------------------------- measuring
def same(a, b) -> bool:
    """Bit for bit the same numbers (NaN where NaN), shape and dtype."""
    if isinstance(a, tuple):
        return all(same(x, y) for x, y in zip(a, b, strict=True))
    a, b = np.asarray(a), np.asarray(b)
    return (
        a.shape == b.shape
        and a.dtype == b.dtype
        and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    )


def max_diff(a, b) -> float:
    """0.0 if bit for bit the same, else the largest |a - b| (inf: shapes, NaNs or
    non-float values differ)."""
    if isinstance(a, (tuple, dict)):
        pairs = (
            zip(a.values(), b.values(), strict=True)
            if isinstance(a, dict)
            else zip(a, b, strict=True)
        )
        return max(max_diff(x, y) for x, y in pairs)
    if same(a, b):
        return 0.0
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype.kind != "f" or b.dtype.kind != "f":
        return math.inf
    fa, fb = np.isfinite(a), np.isfinite(b)
    if not np.array_equal(fa, fb) or not same(a[~fa], b[~fb]):
        return math.inf
    return float(np.max(np.abs(a[fa] - b[fb]), initial=0.0))


TOL = 1e-12  # what "the same results" allows where bit for bit is not kept


def per_call_us(fn, repeat: int, budget_s: float = 0.05) -> float:
    """Best over `repeat` rounds of the mean time of one call, microseconds."""
    fn()
    n = 1
    while True:  # calls per round: enough for ~budget_s
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > budget_s / 4 or n > 1e5:
            break
        n *= 4
    n = max(1, int(n * budget_s / max(dt, 1e-9)))
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return 1e6 * best


def _cases(rng):
    """(name, workload, reference call, new call) for every function benchmarked."""
    st = ref_neutral_stance()
    q_stand = ref_joints_from_feet_body(st)
    # tick: one pose; batch: 12 scales x 48 samples around the stance, as a cycle would
    q1 = q_stand + rng.uniform(-0.15, 0.15, 18)
    qb = q_stand + rng.uniform(-0.3, 0.3, (12, 48, 18))
    feet1 = st + rng.uniform(-0.02, 0.02, (6, 3))
    feetb = st + rng.uniform(-0.04, 0.04, (12, 48, 6, 3))
    look = st + rng.uniform(-0.02, 0.02, (4, 3, 6, 3))  # the guard's lift look-ahead
    stance1 = np.array([True, False, True, False, True, True])
    stanceb = rng.random((48, 6)) < 0.6
    com1 = ref_center_of_mass(q1)
    comb = ref_center_of_mass(qb)
    segs = [rng.uniform(-0.1, 0.1, (576, 9, 3)) for _ in range(4)]
    p_leg = np.array([0.07, -D, -0.065]) + rng.uniform(-0.03, 0.03, (576, 3))
    # joints that change from call to call, as they do in the gait (stability's
    # one-entry memo of the leg frames must not flatter the figures)
    pts = [qb + 1e-6 * i for i in range(3)]

    def cycle(fn, args_list):
        it = [0]

        def call():
            it[0] = (it[0] + 1) % len(args_list)
            return fn(*args_list[it[0]])

        return call

    qbs = [(q,) for q in pts]
    return [
        ("robot.neutral_stance", "tick", ref_neutral_stance, robot.neutral_stance),
        (
            "robot.leg_base_rotation",
            "tick",
            lambda: ref_leg_base_rotation(3),
            lambda: robot.leg_base_rotation(3),
        ),
        ("robot.leg_base_transforms", "tick", ref_leg_base_transforms, robot.leg_base_transforms),
        (
            "kinematics.mdh_transforms(cum)",
            "tick",
            lambda: ref_mdh_transforms(q1[:3], "left", True),
            lambda: kinematics.mdh_transforms(q1[:3], "left", True),
        ),
        (
            "kinematics.mdh_transforms(cum)",
            "batch",
            lambda: ref_mdh_transforms(qb[..., :3], "left", True),
            lambda: kinematics.mdh_transforms(qb[..., :3], "left", True),
        ),
        (
            "kinematics.leg_ik_batch",
            "tick",
            lambda: ref_leg_ik_batch(p_leg[0], "right"),
            lambda: kinematics.leg_ik_batch(p_leg[0], "right"),
        ),
        (
            "kinematics.leg_ik_batch",
            "batch",
            lambda: ref_leg_ik_batch(p_leg, "right"),
            lambda: kinematics.leg_ik_batch(p_leg, "right"),
        ),
        (
            "kinematics.feet_body",
            "tick",
            lambda: ref_feet_body(q1),
            lambda: kinematics.feet_body(q1),
        ),
        (
            "kinematics.feet_body",
            "batch",
            lambda: ref_feet_body(qb),
            lambda: kinematics.feet_body(qb),
        ),
        (
            "kinematics.joints_from_feet_body",
            "tick",
            lambda: ref_joints_from_feet_body(feet1, raise_on_error=False),
            lambda: kinematics.joints_from_feet_body(feet1, raise_on_error=False),
        ),
        (
            "kinematics.joints_from_feet_body",
            "batch",
            lambda: ref_joints_from_feet_body(feetb, raise_on_error=False),
            lambda: kinematics.joints_from_feet_body(feetb, raise_on_error=False),
        ),
        (
            "stability.polygon_margin",
            "tick",
            lambda: ref_polygon_margin(com1, feet1, stance1),
            lambda: stability.polygon_margin(com1, feet1, stance1),
        ),
        (
            "stability.polygon_margin",
            "look-ahead 12",
            lambda: ref_polygon_margin(com1, look, stance1),
            lambda: stability.polygon_margin(com1, look, stance1),
        ),
        (
            "stability.polygon_margin",
            "batch",
            lambda: ref_polygon_margin(comb, feetb, stanceb),
            lambda: stability.polygon_margin(comb, feetb, stanceb),
        ),
        (
            "stability.center_of_mass",
            "tick",
            cycle(ref_center_of_mass, [(q1,), (q1 + 1e-6,)]),
            cycle(stability.center_of_mass, [(q1,), (q1 + 1e-6,)]),
        ),
        (
            "stability.center_of_mass",
            "batch",
            cycle(ref_center_of_mass, qbs),
            cycle(stability.center_of_mass, qbs),
        ),
        (
            "stability.leg_points",
            "batch",
            cycle(ref_leg_points, qbs),
            cycle(stability.leg_points, qbs),
        ),
        (
            "stability.segment_distance",
            "batch 576x9",
            lambda: ref_segment_distance(*segs),
            lambda: stability.segment_distance(*segs),
        ),
        (
            "stability.adjacent_leg_clearance",
            "tick",
            cycle(ref_adjacent_leg_clearance, [(q1,), (q1 + 1e-6,)]),
            cycle(stability.adjacent_leg_clearance, [(q1,), (q1 + 1e-6,)]),
        ),
        (
            "stability.adjacent_leg_clearance",
            "batch",
            cycle(ref_adjacent_leg_clearance, qbs),
            cycle(stability.adjacent_leg_clearance, qbs),
        ),
        (
            "stability.stability_margin",
            "batch",
            lambda: ref_stability_margin(np.zeros(6), qb[0], stanceb),
            lambda: stability.stability_margin(np.zeros(6), qb[0], stanceb),
        ),
    ]


@contextmanager
def reference_patched():
    """The gait library calling the reference implementations instead of the new ones."""
    from ragno.gait import engine, footing

    patches = [
        (kinematics, "joints_from_feet_body", ref_joints_from_feet_body),
        (kinematics, "feet_body", ref_feet_body),
        (kinematics, "leg_ik_batch", ref_leg_ik_batch),
        (stability, "polygon_margin", ref_polygon_margin),
        (stability, "center_of_mass", ref_center_of_mass),
        (stability, "adjacent_leg_clearance", ref_adjacent_leg_clearance),
        (stability, "leg_points", ref_leg_points),
        (robot, "neutral_stance", ref_neutral_stance),
        (engine, "neutral_stance", ref_neutral_stance),
        (footing, "neutral_stance", ref_neutral_stance),
    ]
    saved = [(m, name, getattr(m, name)) for m, name, _ in patches]
    try:
        for m, name, fn in patches:
            setattr(m, name, fn)
        yield
    finally:
        for m, name, fn in saved:
            setattr(m, name, fn)


def gait_figures(repeat: int, ticks: int) -> dict:
    from kinsim import KinematicWalk

    from ragno.gait import stride
    from ragno.gait.settings import GaitSettings

    def walk():
        w = KinematicWalk(GaitSettings(gait="tripod"))
        times = []
        for k in range(ticks):
            t0 = time.perf_counter()
            w.step({"velocity": (0.16, 0.0, 0.0)} if k == 0 else None)
            times.append(time.perf_counter() - t0)
        return w, 1000 * float(np.mean(times))

    out = {}
    w0 = KinematicWalk(GaitSettings(gait="tripod"))
    for _ in range(20):
        w0.step({"velocity": (0.16, 0.0, 0.0)})
    spec, lim = w0.eng._spec(), w0.eng.limiter
    # a slightly different command each call, as a new one from the planner would be
    tws = [stride.COARSE[:, None] * np.array([0.16 + 1e-4 * k, 0.0, 0.0]) for k in range(4)]
    it = [0]

    def evaluate():
        it[0] = (it[0] + 1) % len(tws)
        return lim.evaluate(tws[it[0]], spec)

    new_ev = evaluate()
    new_us = per_call_us(evaluate, repeat, 0.3)
    with reference_patched():
        it[0] = 0
        ref_ev = evaluate()
        ref_us = per_call_us(evaluate, repeat, 0.3)
    out["StrideLimiter.evaluate"] = {
        "ref_ms": round(ref_us / 1000, 3),
        "new_ms": round(new_us / 1000, 3),
        "speedup": round(ref_us / new_us, 2),
        "max_diff": max_diff(ref_ev, new_ev),
    }
    best_new, best_ref = math.inf, math.inf
    for _ in range(max(1, repeat // 2)):
        w_new, ms = walk()
        best_new = min(best_new, ms)
        with reference_patched():
            w_ref, ms = walk()
        best_ref = min(best_ref, ms)
    rn, rr = w_new.record(), w_ref.record()
    out["engine ms/tick (kinematic walk)"] = {
        "ref_ms": round(best_ref, 3),
        "new_ms": round(best_new, 3),
        "speedup": round(best_ref / best_new, 2),
        "max_diff": (
            max_diff((rn.q, rn.feet, rn.margin), (rr.q, rr.feet, rr.margin))
            if rn.reasons == rr.reasons
            else math.inf
        ),
    }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_stability", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--repeat", type=int, default=5, help="rounds per figure, best kept (5)")
    ap.add_argument("--ticks", type=int, default=300, help="ticks of the kinematic walk (300)")
    ap.add_argument("--no-gait", action="store_true", help="only the per-function figures")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    rows = []
    for name, load, ref, new in _cases(rng):
        diff = max_diff(ref(), new())
        ref_us = per_call_us(ref, args.repeat)
        new_us = per_call_us(new, args.repeat)
        rows.append(
            {
                "function": name,
                "workload": load,
                "ref_us": round(ref_us, 1),
                "new_us": round(new_us, 1),
                "speedup": round(ref_us / new_us, 1),
                "max_diff": diff,
            }
        )
    gait = {} if args.no_gait else gait_figures(args.repeat, args.ticks)
    if args.json:
        print(json.dumps({"functions": rows, "gait": gait}))
    else:

        def agree(d):
            return "bit-identical" if d == 0 else f"max |diff| {d:.1e}"

        print(
            f"{'function':36s} {'workload':14s} {'ref us':>10s} {'new us':>10s} "
            f"{'speedup':>8s}  result vs ref"
        )
        for r in rows:
            print(
                f"{r['function']:36s} {r['workload']:14s} {r['ref_us']:10.1f} "
                f"{r['new_us']:10.1f} {r['speedup']:7.1f}x  {agree(r['max_diff'])}"
            )
        for k, r in gait.items():
            print(
                f"{k:51s} {r['ref_ms']:8.3f} ms {r['new_ms']:7.3f} ms {r['speedup']:6.2f}x  "
                f"{agree(r['max_diff'])}"
            )
    worst = max([r["max_diff"] for r in rows] + [r["max_diff"] for r in gait.values()])
    return 0 if worst <= TOL else 1


if __name__ == "__main__":
    sys.exit(main())
