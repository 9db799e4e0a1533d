"""The legs' IK, FK, clearance and CoM, compiled: kinematics' and stability's bits.

The IK of the six legs' body-frame feet (`ragno.robot.kinematics._ik`: both hip-yaw
branches, the reason codes, each foot taken to its leg base as kinematics does it), one
pose's FK in the leg bases (its `_fk`), and the leg figures of a pose
(`stability.adjacent_leg_clearance` and `center_of_mass` in one pass: the closed-form leg
chain, the 36 segment distances), one pose's CoM by the same pass."""

from __future__ import annotations

import math

import numpy as np

from ragno.robot.kernels.jit import _c, _jit


@_jit
def _wrap(v):  # pragma: no cover - compiled
    """v % (2 * pi) as Python forms it: v itself within [0, 2 pi) (where fmod is exact;
    a -0.0 kept, which the subtraction of pi that follows takes to the same -pi), else
    the modulo."""
    if 0.0 <= v < 2 * math.pi:
        return v
    return v % (2 * math.pi)


@_jit
def _ik_point(x, y, z, s, es, lim_lo, lim_hi, d, l1, l2, l3, eps, check):  # pragma: no cover
    """kinematics._ik of one leg-base point, leg sign s: (q1, q2, q3, reason code). Its
    `_ik_branch` with rho = +e, then, where that one's code is > 1 (and `check`), with
    rho = -e, kept if that one has no fault."""
    r2 = x * x + y * y
    dead = r2 < d * d
    t = r2 - d * d
    if t < 0.0:  # np.maximum(t, 0.0): a NaN stays NaN
        t = 0.0
    e = math.sqrt(t)
    out1 = out2 = out3 = math.nan
    out_code = 0
    for branch in range(2):
        rho = e if branch == 0 else -e
        q1 = math.atan2(y, x) + math.atan2(d, rho)
        u = rho - l1
        c2 = u * u + z * z
        cos3 = (c2 - l2 * l2 - l3 * l3) / (2 * l2 * l3)
        beyond = cos3 > 1 + eps
        close = cos3 < -1 - eps
        if cos3 < -1.0:  # np.maximum / np.minimum (a NaN stays NaN)
            cos3 = -1.0
        if cos3 > 1.0:
            cos3 = 1.0
        q3 = math.atan2(es * math.sqrt(1.0 - cos3 * cos3), cos3)
        q2 = s * math.atan2(z, u) + math.atan2(l3 * math.sin(-q3), l3 * math.cos(q3) + l2)
        a1 = _wrap(q1 + math.pi) - math.pi
        a2 = _wrap(q2 + math.pi) - math.pi
        code = 1 if dead else (2 if beyond else (3 if close else 0))
        if (check or branch == 1) and code == 0:
            if not (lim_lo[0] <= a1 <= lim_hi[0]):
                code = 4
            elif not (lim_lo[1] <= a2 <= lim_hi[1]):
                code = 4
            elif not (lim_lo[2] <= q3 <= lim_hi[2]):
                code = 4
        if branch == 1 and code != 0:
            break  # the first branch's angles and reason stand
        if dead or beyond or close:
            a1 = a2 = q3 = math.nan
        out1, out2, out3, out_code = a1, a2, q3, code
        if not (check and code > 1):
            break
    return out1, out2, out3, out_code


@_jit
def _to_base(f, r, t, i):  # pragma: no cover - compiled
    """kinematics.to_leg_bases of leg i's foot f (3,): (x, y, z), the same plain sums."""
    x, y, z = f[0] - t[i, 0], f[1] - t[i, 1], f[2] - t[i, 2]
    return (
        (x * r[i, 0, 0] + y * r[i, 1, 0]) + z * r[i, 2, 0],
        (x * r[i, 0, 1] + y * r[i, 1, 1]) + z * r[i, 2, 1],
        (x * r[i, 0, 2] + y * r[i, 1, 2]) + z * r[i, 2, 2],
    )


@_jit
def _ik_foot(f, i, es, check, ik):  # pragma: no cover - compiled
    """`_ik_point` of leg i's body-frame foot f (3,); ik: kinematics.ik_consts()."""
    r, t, signs, lo, hi, c = ik
    x, y, z = _to_base(f, r, t, i)
    return _ik_point(x, y, z, signs[i], es, lo, hi, c[0], c[1], c[2], c[3], c[4], check)


@_jit
def _fk(q, signs, lens):  # pragma: no cover - compiled
    """kinematics._fk of the six legs' joints q (18,) (finite), leg signs (6,), lens (L1, L2,
    L3, D): (the feet in their leg bases (6, 3), True), or (empty, False) if q is not
    finite."""
    for k in range(18):
        if not math.isfinite(q[k]):
            return np.empty((0, 3)), False
    l1, l2, l3, d = lens[0], lens[1], lens[2], lens[3]
    out = np.empty((6, 3))
    for i in range(6):
        q1, q2, q3 = q[3 * i], q[3 * i + 1], q[3 * i + 2]
        rho = l1 + l2 * math.cos(q2) + l3 * math.cos(q2 + q3)
        h = l2 * math.sin(q2) + l3 * math.sin(q2 + q3)
        c1, s1 = math.cos(q1), math.sin(q1)
        out[i, 0] = c1 * rho + s1 * d
        out[i, 1] = s1 * rho - c1 * d
        out[i, 2] = signs[i] * h
    return out, True


@_jit
def _ik(feet, es, check, ik):  # pragma: no cover - compiled
    """kinematics._ik of body-frame feet (N, 6, 3) in their leg bases: q (N, 6, 3) and the
    reason codes (N, 6), `_ik_foot` by foot."""
    n = feet.shape[0]
    q = np.empty(feet.shape)
    reason = np.empty((n, 6), np.int64)
    for k in range(n):
        for i in range(6):
            a1, a2, a3, code = _ik_foot(feet[k, i], i, es, check, ik)
            q[k, i, 0], q[k, i, 1], q[k, i, 2] = a1, a2, a3
            reason[k, i] = code
    return q, reason


@_jit
def _pose_figures(
    q, rot, tr, side, lens, com_links, mass, pairs, rad, mc, total, pts, clear, com
):  # pragma: no cover - compiled
    """stability.adjacent_leg_clearance and center_of_mass of one pose q (6, 3) (finite),
    into clear (4,) and com (3,); pts (6, 4, 3) scratch. The constants: `_leg_figures`."""
    l1, l2, l3, dd = lens[0], lens[1], lens[2], lens[3]
    mom0 = mom1 = mom2 = 0.0
    for i in range(6):
        c1, s1 = math.cos(q[i, 0]), math.sin(q[i, 0])
        c2, s2 = math.cos(q[i, 1]), math.sin(q[i, 1])
        q23 = q[i, 1] + q[i, 2]
        c23, s23 = math.cos(q23), math.sin(q23)
        rho2 = l1 + l2 * c2
        h2 = l2 * s2
        rho = rho2 + l3 * c23
        h = h2 + l3 * s23
        s = side[i]
        r00, r01, r10, r11, r22 = rot[i, 0], rot[i, 1], rot[i, 2], rot[i, 3], rot[i, 4]
        # leg points (stability._Legs.points): mount, hip pitch, knee, foot
        pts[i, 0, 0], pts[i, 0, 1], pts[i, 0, 2] = tr[i, 0], tr[i, 1], tr[i, 2]
        for k in range(1, 4):
            if k == 1:
                x, y, z = l1 * c1, l1 * s1, 0.0
            elif k == 2:
                x, y, z = rho2 * c1, rho2 * s1, s * h2
            else:
                x, y, z = c1 * rho + s1 * dd, s1 * rho - c1 * dd, s * h
            pts[i, k, 0] = (r00 * x + r01 * y) + tr[i, 0]
            pts[i, k, 1] = (r10 * x + r11 * y) + tr[i, 1]
            pts[i, k, 2] = r22 * z + tr[i, 2]
        # mass moment (stability._Legs.mass_moment)
        cx, cy, cz = com_links[0, 0, i], com_links[0, 1, i], com_links[0, 2, i]
        x0, y0, z0 = c1 * cx - s1 * cy, s1 * cx + c1 * cy, cz
        cx, cy, cz = com_links[1, 0, i], com_links[1, 1, i], com_links[1, 2, i]
        u = l1 + (c2 * cx - s2 * cy)
        v = 0.0 + (s2 * cx + c2 * cy)
        w = -s * cz
        x1, y1, z1 = c1 * u - s1 * w, s1 * u + c1 * w, s * v
        cx, cy, cz = com_links[2, 0, i], com_links[2, 1, i], com_links[2, 2, i]
        u = rho2 + (c23 * cx - s23 * cy)
        v = h2 + (s23 * cx + c23 * cy)
        w = -s * cz
        x2, y2, z2 = c1 * u - s1 * w, s1 * u + c1 * w, s * v
        mx = ((0.0 + mass[0] * x0) + mass[1] * x1) + mass[2] * x2
        my = ((0.0 + mass[0] * y0) + mass[1] * y1) + mass[2] * y2
        mz = ((0.0 + mass[0] * z0) + mass[1] * z1) + mass[2] * z2
        bx, by, bz = r00 * mx + r01 * my, r10 * mx + r11 * my, r22 * mz
        ex, ey, ez = bx + mass[3] * tr[i, 0], by + mass[3] * tr[i, 1], bz + mass[3] * tr[i, 2]
        if i == 0:
            mom0, mom1, mom2 = ex, ey, ez
        else:
            mom0, mom1, mom2 = mom0 + ex, mom1 + ey, mom2 + ez
    com[0] = (mc[0] + mom0) / total
    com[1] = (mc[1] + mom1) / total
    com[2] = (mc[2] + mom2) / total
    # segment distances (stability._segment_distance), the minimum of each leg pair's 9
    for pr in range(4):
        best = math.inf
        for m in range(9):
            row = 9 * pr + m
            la, ja, lb, jb = pairs[row, 0], pairs[row, 1], pairs[row, 2], pairs[row, 3]
            p0x, p0y, p0z = pts[la, ja, 0], pts[la, ja, 1], pts[la, ja, 2]
            q0x, q0y, q0z = pts[lb, jb, 0], pts[lb, jb, 1], pts[lb, jb, 2]
            d1x, d1y, d1z = (
                pts[la, ja + 1, 0] - p0x,
                pts[la, ja + 1, 1] - p0y,
                pts[la, ja + 1, 2] - p0z,
            )
            d2x, d2y, d2z = (
                pts[lb, jb + 1, 0] - q0x,
                pts[lb, jb + 1, 1] - q0y,
                pts[lb, jb + 1, 2] - q0z,
            )
            rx, ry, rz = p0x - q0x, p0y - q0y, p0z - q0z
            a = d1x * d1x + d1y * d1y + d1z * d1z
            e = d2x * d2x + d2y * d2y + d2z * d2z
            f = d2x * rx + d2y * ry + d2z * rz
            c = d1x * rx + d1y * ry + d1z * rz
            bb = d1x * d2x + d1y * d2y + d1z * d2z
            tiny = 1e-18
            denom = a * e - bb * bb
            safe_a = a if a > tiny else 1.0
            safe_e = e if e > tiny else 1.0
            sv = (bb * f - c * e) / denom if denom > 1e-12 * a * e else 0.0
            sv = min(max(sv, 0.0), 1.0)
            t = (bb * sv + f) / safe_e
            t_c = min(max(t, 0.0), 1.0)
            if t < 0 or t > 1:
                sv = min(max((bb * t_c - c) / safe_a, 0.0), 1.0)
            t = t_c
            if a <= tiny:
                sv = 0.0
            if e <= tiny:
                t = 0.0
            elif a <= tiny:
                t = min(max(f / safe_e, 0.0), 1.0)
            if e <= tiny and a > tiny:
                sv = min(max(-c / safe_a, 0.0), 1.0)
            dx = (p0x + sv * d1x) - (q0x + t * d2x)
            dy = (p0y + sv * d1y) - (q0y + t * d2y)
            dz = (p0z + sv * d1z) - (q0z + t * d2z)
            dist = math.sqrt(dx * dx + dy * dy + dz * dz) - rad[row]
            if dist < best:
                best = dist
        clear[pr] = best


@_jit
def _leg_figures(
    q, rot, tr, side, lens, com_links, mass, pairs, rad, mc, total
):  # pragma: no cover
    """stability.adjacent_leg_clearance and center_of_mass of q (B, 6, 3) (finite):
    ((B, 4) clearance, (B, 3) CoM), each the numpy path's operations in its order. rot
    (6, 5): the base rotations' non-zero terms r00 r01 r10 r11 r22; tr (6, 3) the mounts;
    side (6,) the legs' sign; lens (L1, L2, L3, D); com_links (3, 3, 6) the link CoMs
    (link, axis, leg); mass (4,): the link masses and their sum; pairs (36, 4) la ja lb
    jb; rad (36,) the radius sums; mc (3,) body mass x body CoM; total the robot's mass."""
    nb = q.shape[0]
    clear = np.empty((nb, 4))
    com = np.empty((nb, 3))
    pts = np.empty((6, 4, 3))
    for b in range(nb):
        _pose_figures(
            q[b], rot, tr, side, lens, com_links, mass, pairs, rad, mc, total, pts,
            clear[b], com[b],
        )  # fmt: skip
    return clear, com


@_jit
def _com_one(q, lc):  # pragma: no cover - compiled
    """stability.center_of_mass of one pose q (18,), `_pose_figures`'s (lc:
    stability.leg_consts()): (com (3,), True), or (empty, False) if q is not finite."""
    for k in range(18):
        if not math.isfinite(q[k]):
            return np.empty(0), False
    rot, tr, side, lens, com_links, mass, pairs, rad, mc, total = lc
    com = np.empty(3)
    _pose_figures(
        q.reshape(6, 3), rot, tr, side, lens, com_links, mass, pairs, rad, mc, total,
        np.empty((6, 4, 3)), np.empty(4), com,
    )  # fmt: skip
    return com, True


def leg_fk(q: np.ndarray, signs: np.ndarray, lens: np.ndarray) -> np.ndarray | None:
    """`_fk` of q (18,) (made contiguous); None where q is not finite."""
    out, finite = _fk(_c(q), signs, lens)
    return out if finite else None


def leg_ik(feet: np.ndarray, es: float, check: bool, consts: tuple):
    """`_ik` on body-frame feet (N, 6, 3) (made contiguous); consts: kinematics.ik_consts()."""
    return _ik(_c(feet), float(es), bool(check), consts)


def leg_figures(q: np.ndarray, consts: tuple) -> tuple[np.ndarray, np.ndarray]:
    """`_leg_figures` on finite q (B, 6, 3) (made contiguous); consts as stability builds
    them (`stability.leg_consts()`)."""
    return _leg_figures(_c(q), *consts)


def com_one(q: np.ndarray, consts: tuple) -> np.ndarray | None:
    """`_com_one` of q (18,) (made contiguous); None where q is not finite."""
    com, finite = _com_one(_c(q), consts)
    return com if finite else None
