"""Leg and whole-robot kinematics of Ragno: MD-H tables, FK, the paper's geometric IK.

The servos' pulse <-> angle map and joint limits are `ragno.robot.servo` (their names are
re-exported here); the body's motion from its feet is `ragno.robot.motion`.

Convention (see docs/kinematics.md for the derivation and the paper's misprints)
-------------------------------------------------------------------------------
Modified D-H (Craig): the transform from link frame i-1 to link frame i is

    A_i = Rx(alpha_{i-1}) · Tx(a_{i-1}) · Rz(theta_offset_i + q_i) · Tz(d_i)

with rows ``(alpha_prev, a_prev, theta_offset, d)`` from `mdh_table` (q_4 = 0: frame 4 is
the foot point, the centre of the foot sphere). Right leg = the paper's Table 1;
left leg = its mirror image: alpha_1 = -pi/2 and d_4 = -d (the paper's sentence, with the
sign of alpha_1 that the mirror requires). Mirroring flips every z axis, so the left base
frame points z *down* (`ragno.robot.leg_base_transform` includes that), and the same joint
vector q puts a left leg in the mirror image of a right leg's pose. In its own base frame
the left foot is the right foot with z negated.

A MuJoCo chain built from `mdh_table` is exactly `leg_fk`: body i is placed in body i-1 at
``pos = (a, -sin(alpha)·d, cos(alpha)·d)`` and ``quat = Rx(alpha)·Rz(theta_offset)``
(`mdh_fixed_poses` computes both) with a hinge about its local z axis whose angle is q_i;
this works because Rz(q) commutes with Tz(d).

IK (paper eqs 1, 2a-b and 3): with r = |(x, y)|, e = sqrt(r² - d²), c = |(e - l1, z)|,

    q1 = atan2(y, x) + atan2(d, e)                                      (1)
    cos q3 = (c² - l2² - l3²) / (2 l2 l3)                               (2a)
    q3 = atan2(-+sqrt(1 - cos² q3), cos q3)   (- elbow up, + elbow down) (2b)
    q2 = s·atan2(z, e - l1) + atan2(l3 sin(-q3), l3 cos q3 + l2)        (3)

with s = +1 right, -1 left. For the right leg (3) is the paper's (3a) verbatim; for the
left leg it is (3b)'s first term with (3a)'s f (the printed (3b) inverts neither table:
tests/test_kinematics.py shows it). "Elbow up" (q3 <= 0) is the knee above the line
hip-pitch to foot on both sides. (1) is one of two hip-yaw branches: with e replaced by
-e (and e - l1 by -e - l1) the foot lies behind the yaw axis; near the hip only that
branch is inside the joint limits, so the IK tries it where (1) fails.
"""

from __future__ import annotations

import math

import numpy as np

from ragno.robot import kernels
from ragno.robot.geometry import BASE_TRANSFORMS, LEG_NAMES, ROBOT, SIDES, leg_index

# The servos are part of the kinematics: their names are used from here too.
from ragno.robot.servo import (  # noqa: F401
    _LIM_HI,
    _LIM_LO,
    DEG_PER_US,
    JOINT_LIMITS,
    JOINT_LIMITS_18,
    JOINT_NAMES,
    NEUTRAL_ANGLE,
    PULSE_DIRECTION,
    PULSE_MAX_US,
    PULSE_MIN_US,
    PULSE_NEUTRAL_US,
    RAD_PER_US,
    angle_to_pulse_us,
    angles_to_pulses_us,
    pulse_us_to_angle,
    pulses_us_to_angles,
    within_limits,
)

L1, L2, L3, D = ROBOT.leg.l1, ROBOT.leg.l2, ROBOT.leg.l3, ROBOT.leg.d
REACH_MAX = L2 + L3  # largest distance hip-pitch axis -> foot
REACH_MIN = L3 - L2  # smallest (knee fully folded)
_IK_EPS = 1e-12  # round-off allowance on |cos q3| <= 1 at the workspace boundary


class UnreachableError(ValueError):
    """A foot point the leg cannot reach; `reason` is one of REASONS, `leg` when known."""

    REASONS = ("dead_zone", "beyond_reach", "too_close", "joint_limits")

    def __init__(self, message: str, reason: str, leg: str | None = None):
        super().__init__(message)
        self.reason = reason
        self.leg = leg


def _sign(side: str) -> float:
    if side == "right":
        return 1.0
    if side == "left":
        return -1.0
    raise ValueError(f"side must be 'left' or 'right', not {side!r}")


# ---------------------------------------------------------------------------- MD-H
def mdh_table(side: str) -> np.ndarray:
    """(4, 4) MD-H rows (alpha_prev, a_prev, theta_offset, d) of a leg, links 1..4."""
    s = _sign(side)
    return np.array(
        [
            [0.0, 0.0, 0.0, 0.0],
            [s * math.pi / 2, L1, 0.0, 0.0],
            [0.0, L2, 0.0, 0.0],
            [0.0, L3, 0.0, s * D],
        ]
    )


def _mdh_matrix(alpha, a, theta, d):
    """Rx(alpha) Tx(a) Rz(theta) Tz(d), batched over the shape of theta."""
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = _cos_sin_exact(alpha)
    t = np.zeros(theta.shape + (4, 4))
    t[..., 0, 0], t[..., 0, 1], t[..., 0, 3] = ct, -st, a
    t[..., 1, 0], t[..., 1, 1], t[..., 1, 2], t[..., 1, 3] = st * ca, ct * ca, -sa, -sa * d
    t[..., 2, 0], t[..., 2, 1], t[..., 2, 2], t[..., 2, 3] = st * sa, ct * sa, ca, ca * d
    t[..., 3, 3] = 1.0
    return t


def _cos_sin_exact(alpha: float) -> tuple[float, float]:
    ca, sa = math.cos(alpha), math.sin(alpha)
    # Exact zeros for the quarter turns so FK(table) and the closed form agree bit-for-bit
    # in structure (cos(pi/2) = 6e-17 otherwise leaks into every product).
    if abs(ca) < 1e-15:
        ca = 0.0
    if abs(sa) < 1e-15:
        sa = 0.0
    return ca, sa


class _MdhFixed:
    """The parts of a leg's A_1..A_4 that do not depend on q, computed once from mdh_table.

    `template` (..., 4, 4, 4) holds every entry of `_mdh_matrix` that is not a function
    of q_1..q_3 (a, alpha terms, d terms, the last row, and all of A_4, whose angle is
    0 + 0); `chain` fills in the rest. Element by element these are the same products
    `_mdh_matrix` computes, so the matrices are bit for bit the same.
    """

    def __init__(self, sides: tuple[str, ...]):
        tables = np.stack([mdh_table(side) for side in sides])  # (n, 4, 4)
        cs = np.array([[_cos_sin_exact(al) for al in tab[:, 0]] for tab in tables])
        th0, a, d = tables[..., 2], tables[..., 1], tables[..., 3]
        ca, sa = cs[..., 0], cs[..., 1]
        # A_i at q = 0 (th0 + 0.0, as _mdh_matrix gets for q_4), then the entries that
        # depend on q_1..q_3 cleared: chain writes them
        t = np.stack(
            [
                np.stack(
                    [
                        _mdh_matrix(alpha, a[n, k], th0[n, k] + 0.0, d[n, k])
                        for k, alpha in enumerate(tables[n, :, 0])
                    ]
                )
                for n in range(len(sides))
            ]
        )  # (n, 4, 4, 4)
        t[:, :3, 0:3, 0:2] = 0.0
        self.template = t if len(sides) > 1 else t[0]
        self.th0 = (th0 if len(sides) > 1 else th0[0])[..., :3]
        self.ca = (ca if len(sides) > 1 else ca[0])[..., :3]
        self.sa = (sa if len(sides) > 1 else sa[0])[..., :3]
        for arr in (self.template, self.th0, self.ca, self.sa):
            arr.flags.writeable = False

    def chain(self, q) -> np.ndarray:
        """A_1..A_4 (..., [legs,] 4, 4, 4) for joints q (..., [legs,] 3)."""
        theta = self.th0 + q
        ct, st = np.cos(theta), np.sin(theta)
        t = np.empty(theta.shape[:-1] + self.template.shape[-3:])
        t[...] = self.template
        t3 = t[..., :3, :, :]
        t3[..., 0, 0], t3[..., 0, 1] = ct, -st
        t3[..., 1, 0], t3[..., 1, 1] = st * self.ca, ct * self.ca
        t3[..., 2, 0], t3[..., 2, 1] = st * self.sa, ct * self.sa
        return t


_MDH_SIDE = {side: _MdhFixed((side,)) for side in ("left", "right")}


def _mdh_cumulate(t) -> np.ndarray:
    """In place: A_1..A_4 (..., 4, 4, 4) -> base <- frame 1..4 (the same matmuls, in order)."""
    for k in range(1, 4):
        t[..., k, :, :] = t[..., k - 1, :, :] @ t[..., k, :, :]
    return t


def mdh_transforms(q, side: str, cumulative: bool = False) -> np.ndarray:
    """Link transforms A_1..A_4 of a leg for joints q (..., 3): array (..., 4, 4, 4).

    ``[..., i, :, :]`` is A_{i+1} (frame i <- frame i+1); with ``cumulative=True`` it is
    base <- frame i+1 instead (frame 4 = foot point), which is what a drawing needs.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 3:
        raise ValueError(f"q must have shape (..., 3), got {q.shape}")
    _sign(side)
    t = _MDH_SIDE[side].chain(q)
    return _mdh_cumulate(t) if cumulative else t


def mdh_fixed_poses(side: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """For a MuJoCo chain: (pos (3,), quat wxyz (4,)) of body i in body i-1, i = 1..4.

    Body i carries a hinge about its local z axis (angle q_i) for i = 1..3; body 4 is the
    foot (no joint). pos/quat are Rx(alpha)·Tx(a)·Rz(theta_offset)·Tz(d).
    """
    out = []
    for alpha, a, th0, d in mdh_table(side):
        pos = np.array([a, -math.sin(alpha) * d, math.cos(alpha) * d])
        qx = np.array([math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0])
        qz = np.array([math.cos(th0 / 2), 0.0, 0.0, math.sin(th0 / 2)])
        w1, x1, y1, z1 = qx
        w2, x2, y2, z2 = qz
        quat = np.array(
            [
                w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            ]
        )
        out.append((pos, quat))
    return out


# ------------------------------------------------------------------------- leg FK/IK
def leg_fk(q, side: str) -> np.ndarray:
    """Foot point (..., 3) in the leg base frame for joints q (..., 3) (= A1·A2·A3·A4)."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 3:
        raise ValueError(f"q must have shape (..., 3), got {q.shape}")
    return _fk(q, _sign(side))


def _fk(q, s):
    """leg_fk with s = +1 right / -1 left, a float or an array (e.g. (6,) per leg)."""
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    rho = L1 + L2 * np.cos(q2) + L3 * np.cos(q2 + q3)  # radial reach of the foot
    h = L2 * np.sin(q2) + L3 * np.sin(q2 + q3)  # height in the leg's vertical plane
    c1, s1 = np.cos(q1), np.sin(q1)
    out = np.empty(q.shape)
    out[..., 0] = c1 * rho + s1 * D
    out[..., 1] = s1 * rho - c1 * D
    out[..., 2] = s * h
    return out


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def elbow_sign(elbow: str) -> float:
    """The IK's sign of q3 for an elbow "up" or "down"."""
    if elbow == "up":
        return -1.0
    if elbow == "down":
        return 1.0
    raise ValueError(f"elbow must be 'up' or 'down', not {elbow!r}")


def leg_ik_batch(p, side: str, elbow: str = "up", check_limits: bool = True):
    """Non-raising IK for planners: (q (..., 3), ok (...,) bool, reason (...,) int).

    `reason` is 0 for a solution, else 1 + the index into UnreachableError.REASONS (the
    first that applies); q is NaN where no solution exists at all (dead zone, out of
    reach) and the nearest-limit-violating solution where only the joint limits fail.
    """
    p = np.asarray(p, dtype=float)
    if p.shape[-1] != 3:
        raise ValueError(f"p must have shape (..., 3), got {p.shape}")
    return _ik(p, _sign(side), elbow_sign(elbow), check_limits)


def _ik(p, s, es: float, check_limits: bool):
    """leg_ik_batch with s = +1 / -1 a float or an array broadcasting to p[..., 0]: all
    six legs in one pass (the operations element by element the same as for one leg).

    The hip-yaw equation has two branches: the foot in front of the yaw axis (radial
    reach rho = +e, eq 1) and behind it (rho = -e: q1 half a turn round, the femur and
    tibia folded back over the hip). Near the hip only the second one is inside the
    joint limits, so where the first fails it is tried too."""
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    r2 = x * x + y * y
    dead = r2 < D * D
    e = np.sqrt(np.maximum(r2 - D * D, 0.0))
    q, reason = _ik_branch(x, y, z, e, dead, s, es, check_limits)
    retry = reason > 1
    if check_limits and retry.any():  # only the points the first branch refused
        sb = np.broadcast_to(s, retry.shape)[retry]
        qb, rb = _ik_branch(x[retry], y[retry], z[retry], -e[retry], dead[retry], sb, es, True)
        ok_b = rb == 0  # else the first branch's reason and angles stand
        sub_q, sub_r = q[retry], reason[retry]
        sub_q[ok_b], sub_r[ok_b] = qb[ok_b], 0
        q[retry], reason[retry] = sub_q, sub_r
    return q, reason == 0, reason


def _ik_branch(x, y, z, rho, dead, s, es: float, check_limits: bool):
    """One hip-yaw branch of the IK, radial reach rho (+e or -e): (q, reason code)."""
    q1 = np.arctan2(y, x) + np.arctan2(D, rho)  # (1); rho = +e is the paper's
    u = rho - L1
    c2 = u * u + z * z
    cos3 = (c2 - L2 * L2 - L3 * L3) / (2 * L2 * L3)  # (2a)
    beyond = cos3 > 1 + _IK_EPS
    close = cos3 < -1 - _IK_EPS
    cos3 = np.minimum(np.maximum(cos3, -1.0), 1.0)  # np.clip, without its Python overhead
    q3 = np.arctan2(es * np.sqrt(1.0 - cos3 * cos3), cos3)  # (2b)
    q2 = s * np.arctan2(z, u) + np.arctan2(L3 * np.sin(-q3), L3 * np.cos(q3) + L2)  # (3)
    q = np.empty(q3.shape + (3,))
    q[..., 0], q[..., 1], q[..., 2] = _wrap(q1), _wrap(q2), q3
    geom_bad = dead | beyond | close
    reason = np.where(dead, 1, np.where(beyond, 2, np.where(close, 3, 0)))
    if check_limits:
        lim_bad = ~((q >= _LIM_LO) & (q <= _LIM_HI)).all(axis=-1) & ~geom_bad
        reason = np.where(lim_bad, 4, reason)
    q = np.where(geom_bad[..., None], np.nan, q)
    return q, reason


def _describe(p, side: str, reason_code: int, q, leg: str | None) -> UnreachableError:
    x, y, z = (float(v) for v in p)
    who = f"leg {leg} ({side})" if leg else f"{side} leg"
    pt = f"({x:.4f}, {y:.4f}, {z:.4f}) m"
    reason = UnreachableError.REASONS[reason_code - 1]
    if reason == "dead_zone":
        r = math.hypot(x, y)
        why = f"inside the r < d dead zone (r={r:.4f} m < d={D} m)"
        msg = f"{who}: foot point {pt} unreachable: {why}"
    elif reason in ("beyond_reach", "too_close"):
        e = math.sqrt(max(x * x + y * y - D * D, 0.0))
        c = math.hypot(e - L1, z)
        if reason == "beyond_reach":
            why = f"beyond reach (hip-pitch to foot {c:.4f} m > l2+l3={REACH_MAX:.4f} m)"
        else:
            why = f"too close to the hip (hip-pitch to foot {c:.4f} m < l3-l2={REACH_MIN:.4f} m)"
        msg = f"{who}: foot point {pt} unreachable: {why}"
    else:
        bad = [
            f"q{j + 1}={math.degrees(q[j]):.1f} deg not in "
            f"[{math.degrees(JOINT_LIMITS[j, 0]):.1f}, {math.degrees(JOINT_LIMITS[j, 1]):.1f}]"
            for j in range(3)
            if not JOINT_LIMITS[j, 0] - 1e-9 <= q[j] <= JOINT_LIMITS[j, 1] + 1e-9
        ]
        msg = f"{who}: foot point {pt} unreachable: outside the joint limits ({'; '.join(bad)})"
    return UnreachableError(msg, reason, leg=leg)


def leg_ik(p, side: str, elbow: str = "up", raise_on_error: bool = True, check_limits=True):
    """Joint angles (..., 3) putting the foot at p (..., 3) in the leg base frame.

    Raises UnreachableError for the first unreachable point (naming it and why); with
    ``raise_on_error=False`` returns ``(q, ok)`` like `leg_ik_batch` instead. Eq (1) takes
    e >= 0 (the foot in front of the hip-yaw axis); where that is outside the limits the
    other branch (e < 0, the leg folded back over the hip) is the answer. Elbow down (q3 >= 0)
    is outside the knee's servo range, so it needs ``check_limits=False``.
    """
    q, ok, reason = leg_ik_batch(p, side, elbow, check_limits)
    if not raise_on_error:
        return q, ok
    if not np.all(ok):
        p = np.asarray(p, dtype=float)
        idx = np.argwhere(~np.atleast_1d(ok))[0]
        pp = p.reshape(-1, 3)[np.ravel_multi_index(idx, np.atleast_1d(ok).shape)]
        qq = q.reshape(-1, 3)[np.ravel_multi_index(idx, np.atleast_1d(ok).shape)]
        rc = int(np.atleast_1d(reason)[tuple(idx)])
        err = _describe(pp, side, rc, qq, None)
        if p.ndim > 1:
            err.args = (f"{err.args[0]} [at index {tuple(int(i) for i in idx)}]",)
        raise err
    return q


# ------------------------------------------------------------------ whole robot (eq 4)
def rpy_matrix(rpy) -> np.ndarray:
    """(..., 3, 3) rotation from (roll, pitch, yaw): R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    rpy = np.asarray(rpy, dtype=float)
    cr, sr = np.cos(rpy[..., 0]), np.sin(rpy[..., 0])
    cp, sp = np.cos(rpy[..., 1]), np.sin(rpy[..., 1])
    cy, sy = np.cos(rpy[..., 2]), np.sin(rpy[..., 2])
    r = np.empty(rpy.shape[:-1] + (3, 3))
    r[..., 0, 0], r[..., 0, 1], r[..., 0, 2] = (
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
    )
    r[..., 1, 0], r[..., 1, 1], r[..., 1, 2] = (
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
    )
    r[..., 2, 0], r[..., 2, 1], r[..., 2, 2] = -sp, cp * sr, cp * cr
    return r


def rpy_matrix_one(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """rpy_matrix of one (roll, pitch, yaw) of floats: its operations in Python floats
    (libm's cos and sin, which numpy's are), the same bits without numpy's overhead on
    0-d arrays (the gait's level rotation, every tick)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr),
        ]
    )


def matrix_rpy(r) -> np.ndarray:
    """(..., 3) (roll, pitch, yaw) of rotation matrices (..., 3, 3); inverse of rpy_matrix."""
    r = np.asarray(r, dtype=float)
    yaw = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    pitch = np.arctan2(-r[..., 2, 0], np.hypot(r[..., 2, 1], r[..., 2, 2]))
    roll = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    return np.stack([roll, pitch, yaw], axis=-1)


def body_transform(pose) -> np.ndarray:
    """(..., 4, 4) world <- body for a body pose (..., 6) = (x, y, z, roll, pitch, yaw)."""
    pose = np.asarray(pose, dtype=float)
    if pose.shape[-1] != 6:
        raise ValueError(f"body pose must have shape (..., 6), got {pose.shape}")
    t = np.zeros(pose.shape[:-1] + (4, 4))
    t[..., :3, :3] = rpy_matrix(pose[..., 3:])
    t[..., :3, 3] = pose[..., :3]
    t[..., 3, 3] = 1.0
    return t


_BASES = BASE_TRANSFORMS  # (6, 4, 4) body <- leg base: the paper's O_i (read-only)
_BASE_R, _BASE_T = _BASES[:, :3, :3], _BASES[:, :3, 3]
_BASE_RT = _BASE_R.transpose(0, 2, 1)  # each leg's R.T, as feet_body's products take it
_LEG_SIGNS = np.array([_sign(side) for side in SIDES])  # (6,) +1 right, -1 left
_FK_LENS = np.array([L1, L2, L3, D], dtype=float)  # as `kernels.leg_fk` takes them
# writeable copies: one compiled signature (numba types read-only arrays apart)
_IK_CONSTS = tuple(
    np.array(a, dtype=float)
    for a in (_BASE_R, _BASE_T, _LEG_SIGNS, _LIM_LO, _LIM_HI, (D, L1, L2, L3, _IK_EPS))
)


def feet_body(q18) -> np.ndarray:
    """(..., 6, 3) foot points in the body frame for joints q18 (..., 18)."""
    q = np.asarray(q18, dtype=float)
    if q.shape[-1] != 18:
        raise ValueError(f"q18 must have shape (..., 18), got {q.shape}")
    fk = None
    if q.ndim == 1 and kernels.ready:  # one pose (every gait tick): the legs compiled
        fk = kernels.leg_fk(q, _LEG_SIGNS, _FK_LENS)
    if fk is None:
        fk = _fk(q.reshape(q.shape[:-1] + (6, 3)), _LEG_SIGNS)  # all legs in one pass
    if q.ndim == 1:  # one pose: the six vector-matrix products in one call, the same ones
        return (fk[:, None, :] @ _BASE_RT)[:, 0, :] + _BASE_T
    out = np.empty(fk.shape)
    # the rotation leg by leg, as the same matmul, so the result is bit for bit the same
    for i in range(6):
        out[..., i, :] = fk[..., i, :] @ _BASE_R[i].T + _BASE_T[i]
    return out


def robot_fk(body_pose, q18) -> np.ndarray:
    """(..., 6, 3) world foot points: S = O_R · O_i · A1..A4 (paper eq 4)."""
    fb = feet_body(q18)
    t = body_transform(body_pose)
    return np.einsum("...ij,...kj->...ki", t[..., :3, :3], fb) + t[..., None, :3, 3]


def world_to_body(body_pose, points) -> np.ndarray:
    """Points (..., k, 3) in world -> body frame of body_pose (..., 6)."""
    t = body_transform(body_pose)
    pts = np.asarray(points, dtype=float) - t[..., None, :3, 3]
    return pts @ t[..., :3, :3]


def rotate(v, r) -> np.ndarray:
    """v (..., 3) rotated by r (3, 3) (v @ r.T) as plain sums, ((v0 r_j0 + v1 r_j1) +
    v2 r_j2): the compiled kernels repeat them bit for bit (a BLAS product may fuse the
    multiply-adds)."""
    v = np.asarray(v, dtype=float)
    r = np.asarray(r, dtype=float)
    out = np.empty(np.broadcast_shapes(v.shape, (3,)))
    for j in range(3):
        out[..., j] = (v[..., 0] * r[j, 0] + v[..., 1] * r[j, 1]) + v[..., 2] * r[j, 2]
    return out


def to_leg_bases(feet) -> np.ndarray:
    """(..., 6, 3) foot points in the body frame -> each in its leg's base frame, (f - t_i)
    @ r_i as plain sums (`rotate`; `kernels.leg_ik` repeats them)."""
    d = np.asarray(feet, dtype=float) - _BASE_T
    x, y, z, r = d[..., 0], d[..., 1], d[..., 2], _BASE_R
    out = np.empty(d.shape)
    for j in range(3):
        out[..., j] = (x * r[:, 0, j] + y * r[:, 1, j]) + z * r[:, 2, j]
    return out


def joints_from_feet_body(feet, elbow: str = "up", raise_on_error: bool = True):
    """18 joints (..., 18) from foot points in the body frame (..., 6, 3).

    Raises UnreachableError naming the leg; with ``raise_on_error=False`` returns
    ``(q18, ok (..., 6))``.
    """
    feet = np.asarray(feet, dtype=float)
    if feet.shape[-2:] != (6, 3):
        raise ValueError(f"feet must have shape (..., 6, 3), got {feet.shape}")
    q, reason = _ik_legs(feet, elbow_sign(elbow))  # all legs in one pass
    ok = reason == 0
    if raise_on_error and not ok.all():
        p = to_leg_bases(feet)
        i = int(np.flatnonzero(~ok.reshape(-1, 6).all(axis=0))[0])  # the first leg failing
        oki = ok[..., i]
        idx = np.argwhere(~np.atleast_1d(oki))[0]
        flat = np.ravel_multi_index(idx, np.atleast_1d(oki).shape)
        pp, qq = p[..., i, :].reshape(-1, 3)[flat], q[..., i, :].reshape(-1, 3)[flat]
        rc = int(np.atleast_1d(reason[..., i]).ravel()[flat])
        err = _describe(pp, SIDES[i], rc, qq, LEG_NAMES[i])
        fb = feet.reshape(-1, 6, 3)[flat, i]
        err.args = (f"{err.args[0]} (body frame ({fb[0]:.4f}, {fb[1]:.4f}, {fb[2]:.4f}) m)",)
        raise err
    q18 = q.reshape(feet.shape[:-2] + (18,))
    return q18 if raise_on_error else (q18, ok)


def ik_reasons(feet, elbow: str = "up") -> np.ndarray:
    """(..., 6) int: why each body-frame foot (..., 6, 3) is out of reach, 0 if it is
    not, else 1 + the index into UnreachableError.REASONS (`joints_from_feet_body`'s)."""
    return _ik_legs(np.asarray(feet, dtype=float), elbow_sign(elbow))[1]


def ik_consts() -> tuple:
    """The IK's constants as `kernels.leg_ik` takes them: (base rotations (6, 3, 3), mounts
    (6, 3), leg signs (6,), joint limits lo (3,), hi (3,), (D, L1, L2, L3, eps))."""
    return _IK_CONSTS


def _ik_legs(feet, es: float):
    """`_ik` of the six legs' body-frame feet (..., 6, 3): (q (..., 6, 3), reason codes
    (..., 6)), compiled with numba (`ragno.robot.kernels`, the same bits), else in numpy."""
    if not kernels.ready:
        q, _, reason = _ik(to_leg_bases(feet), _LEG_SIGNS, es, True)
        return q, reason
    q, reason = kernels.leg_ik(feet.reshape(-1, 6, 3), es, True, _IK_CONSTS)
    return q.reshape(feet.shape), reason.reshape(feet.shape[:-1])


def robot_ik(body_pose, feet_world, elbow: str = "up", raise_on_error: bool = True):
    """18 joints (..., 18) placing the feet at world points (..., 6, 3) for a body pose."""
    return joints_from_feet_body(world_to_body(body_pose, feet_world), elbow, raise_on_error)


def standing_joints(elbow: str = "up") -> np.ndarray:
    """(18,) joint vector of the nominal standing pose (`ragno.robot.neutral_stance`)."""
    from ragno.robot.geometry import neutral_stance

    return joints_from_feet_body(neutral_stance(), elbow)


def standing_body_pose() -> np.ndarray:
    """(6,) world body pose of the nominal stance at the origin on flat ground (z = 0)."""
    return np.array([0.0, 0.0, ROBOT.body_height, 0.0, 0.0, 0.0])


__all__ = [
    "D",
    "JOINT_LIMITS",
    "JOINT_LIMITS_18",
    "JOINT_NAMES",
    "L1",
    "L2",
    "L3",
    "LEG_NAMES",
    "NEUTRAL_ANGLE",
    "UnreachableError",
    "angle_to_pulse_us",
    "angles_to_pulses_us",
    "body_transform",
    "feet_body",
    "joints_from_feet_body",
    "leg_fk",
    "leg_ik",
    "leg_ik_batch",
    "leg_index",
    "matrix_rpy",
    "mdh_fixed_poses",
    "mdh_table",
    "mdh_transforms",
    "pulse_us_to_angle",
    "pulses_us_to_angles",
    "robot_fk",
    "robot_ik",
    "rpy_matrix",
    "rpy_matrix_one",
    "standing_body_pose",
    "standing_joints",
    "within_limits",
    "world_to_body",
]
