"""Compiled (numba, cached) kernels of the gait's hot float loops: their references' bits.

numba is an optional extra (`pip install 'ragno[fast]'`; `AVAILABLE`: it is installed).
The kernels do the very IEEE operations of the reference in the same order (no fastmath,
so no reassociation or fused multiply-add), so a run gives the same bits with or without
them; tests/test_kernels.py checks that on random inputs. A process uses them once it has
loaded them (`first_call_s`; `warm_up` on a thread). The gait service loads them
(`ENABLED`: numba installed, `RAGNO_KERNELS` not `0`): in lockstep on a thread as it
starts, so the CPU of loading (most of it importing numba) overlaps the rest of the
stack's start, in real time before its first tick (what they save: docs/timing.md). The
first load after a change of this file (numba keys its cache, next to it, on its SHA-256)
compiles them, in a child process (`warm_up`); the ticks take the numpy paths until then.

Kernels:
- `leg_ik`: `ragno.robot.kinematics._ik` of the six legs' body-frame feet (both hip-yaw
  branches, the reason codes), each foot taken to its leg base as kinematics does it;
  `leg_fk` its `_fk` of one pose's 18 joints (the rotation into the body stays numpy's);
- `polygon_margins`: `ragno.robot.stability.polygon_margin` of a flat batch of poses whose
  feet and points are finite: its `_margin_floats` per pose, the contact feet per pose;
- `leg_figures`: `stability.adjacent_leg_clearance` and `center_of_mass` of finite joint
  angles, both in one pass (the closed-form leg chain, the 36 segment distances);
  `com_one` the CoM of one pose by the same pass (the engine's every tick);
- `cycle_feet`: the twist-dependent part of `ragno.gait.stride.cycle_feet` (the stance
  feet carried, the swing blend, the lifted z) for the stride limiter's candidates;
- `scan`: `ragno.gait.stride.StrideLimiter.evaluate` whole (the candidates' cycle feet,
  stride, IK, joint speeds, clearance, CoM and support margin), candidate by candidate;
- `margin_one`, `carry_reach` (`guard`): the stability guard's every tick, one pose's
  support margin and the governor's look-ahead (the feet carried, their reach).
Each batch kernel loops over one of one pose or point (`_margin_pose`, `_ik_foot`,
`_pose_figures`, `_carry_xy`): a kernel calls another by its name, compiled (`_compile`).
The products with a rotation that these repeat (a foot into its leg base, the attitude)
are plain sums in the reference too (`kinematics.to_leg_bases`, `kinematics.rotate`): a
BLAS product forms them with fused multiply-adds, which no kernel here repeats.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

AVAILABLE = importlib.util.find_spec("numba") is not None
ENABLED = AVAILABLE and os.environ.get("RAGNO_KERNELS", "").lower() not in ("0", "false", "no")
# Set once `first_call_s` has compiled or loaded every kernel: callers use them from then
# on. A process that never asks (a planner, a test of something else) never imports numba
# (~0.8 s of CPU); until then, and without numba, callers take their numpy paths, which
# give the same bits, so when the kernels come in changes nothing but the time.
ready = False
_loading = threading.Lock()


_KERNELS: dict[str, object] = {}  # name -> the Python function, in definition order


def _jit(fn):
    """fn, a kernel: plain Python until `_compile` puts its numba dispatcher in its place
    in this module (importing numba only then: it costs a process ~0.5 s that never needs
    a kernel), so that a kernel calls another one by its name, compiled."""
    _KERNELS[fn.__name__] = fn
    return fn


def _compile() -> None:
    """Every kernel's name bound to its numba dispatcher (each compiled on its first call,
    the machine code cached on disk)."""
    import numba

    g = globals()
    for name, fn in _KERNELS.items():
        if g[name] is fn:
            g[name] = numba.njit(cache=True, error_model="numpy")(fn)


@_jit
def _margin_pose(x0, x1, f, c, thr, tol, idx, edges):  # pragma: no cover - compiled
    """stability._margin_floats of one pose: point (x0, x1), feet f (n, 2), contact c (n,);
    thr, tol the degeneracy tolerances; idx (n,), edges (n * n, 6) scratch."""
    n = c.shape[0]
    m = 0
    for i in range(n):
        if c[i]:
            idx[m] = i
            m += 1
    if m < 3:
        return -math.inf
    inside, ne = math.inf, 0
    for ii in range(m):
        ax, ay = f[idx[ii], 0], f[idx[ii], 1]
        for jj in range(m):
            if jj == ii:
                continue
            ex, ey = f[idx[jj], 0] - ax, f[idx[jj], 1] - ay
            length = math.sqrt(ex * ex + ey * ey)
            if not length > tol:
                continue
            left = True
            for kk in range(m):
                k = idx[kk]
                if not ex * (f[k, 1] - ay) - ey * (f[k, 0] - ax) >= thr:
                    left = False
                    break
            if left:
                rx, ry = x0 - ax, x1 - ay
                v = (ex * ry - ey * rx) / length
                if v < inside:  # Python's min(inside, v)
                    inside = v
                edges[ne, 0], edges[ne, 1], edges[ne, 2] = ax, ay, ex
                edges[ne, 3], edges[ne, 4], edges[ne, 5] = ey, rx, ry
                ne += 1
    if ne == 0:
        return -math.inf
    if inside >= 0:
        return inside
    outside = math.inf
    for e in range(ne):
        ax, ay, ex, ey, rx, ry = edges[e]
        den = ex * ex + ey * ey
        t = min(max((rx * ex + ry * ey) / (den if den > 0 else 1.0), 0.0), 1.0)
        d0, d1 = x0 - (ax + t * ex), x1 - (ay + t * ey)
        d = math.sqrt(d0 * d0 + d1 * d1)
        if d < outside:
            outside = d
    return -outside


@_jit
def _tolerances(scale):  # pragma: no cover - compiled
    """polygon_margin's degeneracy tolerances (thr, tol) for the batch's largest contact
    coordinate."""
    scale = max(scale, 1e-9)
    return -1e-12 * scale * scale, 1e-12 * scale


@_jit
def _polygon_margins(x, f, c):  # pragma: no cover - compiled (the test runs it both ways)
    """x (B, 2) points, f (B, n, 2) feet, c (B, n) bool contact: ((B,) margins, True), with
    the degeneracy tolerances scaled by the largest contact coordinate of the whole batch
    (stability.polygon_margin's `scale`); (empty, False) if a point or a contact foot is
    not finite (the numpy path's NaN rules are not repeated here)."""
    nb, n = c.shape
    scale = 0.0
    for b in range(nb):
        if not (math.isfinite(x[b, 0]) and math.isfinite(x[b, 1])):
            return np.empty(0), False
        for i in range(n):
            if c[b, i]:
                if not (math.isfinite(f[b, i, 0]) and math.isfinite(f[b, i, 1])):
                    return np.empty(0), False
                scale = max(scale, abs(f[b, i, 0]), abs(f[b, i, 1]))
    thr, tol = _tolerances(scale)
    out = np.empty(nb)
    idx = np.empty(n, np.int64)
    edges = np.empty((n * n, 6))
    for b in range(nb):
        out[b] = _margin_pose(x[b, 0], x[b, 1], f[b], c[b], thr, tol, idx, edges)
    return out, True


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


@_jit
def _carry_xy(nx, ny, vx, vy, wz, ta):  # pragma: no cover - compiled
    """trajectory.carry of the point (nx, ny) by the twist (vx, vy, wz) over ta: (x, y)."""
    th = wz * ta
    sn, cs = math.sin(th), math.cos(th)
    if abs(th) < 1e-9:
        dx, dy = vx * ta, vy * ta
    else:
        dx, dy = (sn * vx - (1 - cs) * vy) / wz, ((1 - cs) * vx + sn * vy) / wz
    x, y = nx - dx, ny - dy
    return cs * x + sn * y, -sn * x + cs * y


@_jit
def _margin_one(x, f, c):  # pragma: no cover - compiled
    """`_polygon_margins` of one pose, read in place: point x (2+,), feet f (n, 2+), contact
    c (n,) bool; NaN if the point or a contact foot is not finite."""
    if not (math.isfinite(x[0]) and math.isfinite(x[1])):
        return math.nan
    n = c.shape[0]
    scale = 0.0
    for i in range(n):
        if c[i]:
            if not (math.isfinite(f[i, 0]) and math.isfinite(f[i, 1])):
                return math.nan
            scale = max(scale, abs(f[i, 0]), abs(f[i, 1]))
    thr, tol = _tolerances(scale)
    idx = np.empty(n, np.int64)
    edges = np.empty((n * n, 6))
    return _margin_pose(x[0], x[1], f, c, thr, tol, idx, edges)


@_jit
def _carry_reach(feet, tw, tau, ta, es, ik):  # pragma: no cover - compiled
    """guard.governor's look-ahead at one twist tw (3,): each foot of feet (6, 3) carried
    over its own tau (6,) and whether its leg reaches it there (IK within the limits),
    and every foot carried over ta: (reachable (6,) bool, carried (6, 3))."""
    vx, vy, wz = tw[0], tw[1], tw[2]
    ok = np.empty(6, np.bool_)
    ahead = np.empty((6, 3))
    p = np.empty(3)
    for i in range(6):
        p[0], p[1] = _carry_xy(feet[i, 0], feet[i, 1], vx, vy, wz, tau[i])
        p[2] = feet[i, 2]
        ok[i] = _ik_foot(p, i, es, True, ik)[3] == 0
        ahead[i, 0], ahead[i, 1] = _carry_xy(feet[i, 0], feet[i, 1], vx, vy, wz, ta)
        ahead[i, 2] = feet[i, 2]
    return ok, ahead


@_jit
def _cycle_feet(n, tw, tau, stance, ease, zextra, stance_z, b, c, t_st):  # pragma: no cover
    """stride.cycle_feet's twist-dependent part, in its operations and order: n (6, 3) the
    neutral points, tw (S, 3) the twists, tau (K, 6) each sample's stance time (0 in
    swing), stance (K, 6), ease (K, 6) the swing's ground progress, zextra (K, 6) the
    lift (0 in stance). (feet (S, K, 6, 3), aep (S, 6, 3), pep (S, 6, 3))."""
    ns, kn = tw.shape[0], tau.shape[0]
    feet = np.empty((ns, kn, 6, 3))
    aep = np.empty((ns, 6, 3))
    pep = np.empty((ns, 6, 3))
    for j in range(ns):
        vx, vy, wz = tw[j, 0], tw[j, 1], tw[j, 2]
        for i in range(6):  # carried by -t_st / 2 (touchdown), +t_st / 2 (liftoff)
            aep[j, i, 0], aep[j, i, 1] = _carry_xy(n[i, 0], n[i, 1], vx, vy, wz, -0.5 * t_st)
            pep[j, i, 0], pep[j, i, 1] = _carry_xy(n[i, 0], n[i, 1], vx, vy, wz, 0.5 * t_st)
            aep[j, i, 2] = pep[j, i, 2] = n[i, 2]
        for k in range(kn):
            for i in range(6):
                if stance[k, i]:
                    fx, fy = _carry_xy(n[i, 0], n[i, 1], vx, vy, wz, tau[k, i])
                else:
                    px, py = pep[j, i, 0], pep[j, i, 1]
                    fx = px + (aep[j, i, 0] - px) * ease[k, i]
                    fy = py + (aep[j, i, 1] - py) * ease[k, i]
                feet[j, k, i, 0], feet[j, k, i, 1] = fx, fy
                feet[j, k, i, 2] = ((stance_z + b * fx) + c * fy) + zextra[k, i]
    return feet, aep, pep


@_jit
def _scan(
    cyc, tw, stride_max, rot_lb, dt, lims, first, explain, es, ik, lc, memo
):  # pragma: no cover - compiled
    """stride.StrideLimiter.evaluate of candidate twists tw (S, 3): each candidate's cycle
    feet, stride, IK, joint speeds, leg clearance, CoM and support margin, the numpy
    path's operations in its order (the attitude and base products as the plain sums of
    kinematics.rotate and to_leg_bases). cyc: `_cycle_feet`'s inputs but the twists (n,
    tau, stance, ease, zextra, (stance_z, b, c, t_st)); lims (min clearance, joint speed
    max, min margin); es the elbow's sign, ik: kinematics.ik_consts(); lc:
    stability.leg_consts(). With `first`, only what `StrideLimiter.limit` reads: the
    candidates in order up to the first feasible one, each checked up to its first
    failure (stride, reach, joint speed, clearance, margin; reach and joint speed sample
    by sample, so one too fast early stops before its reach is all known) and, with `explain`, the
    first one up to what names its reason and the last one whole; figures left out stay
    at their defaults (reach False, clearance inf, margin -inf). Returns (feasible (S,),
    reach (S, K, 6), feet (S, K, 6, 3), stride (S, 6), stride_ok (S,), clearance (S, K,
    4), speed (S, 18), margin (S, K)). memo: what does not depend on the attitude, kept
    between calls on the same twists and body-frame cycle (`scan_memo`): the cycle's feet,
    the IK and the clearance and CoM of the samples done so far (read, else computed and
    kept), so a call that differs only in rot_lb does the margins alone."""
    n, tau, stance, ease, zextra, zbc = cyc
    ns, kn = tw.shape[0], tau.shape[0]
    made, feet, aep, pep, q_m, code_m, ik_n, clear_m, com_m, fig_n = memo
    if not made[0]:
        f_new, a_new, p_new = _cycle_feet(
            n, tw, tau, stance, ease, zextra, zbc[0], zbc[1], zbc[2], zbc[3]
        )
        feet[:] = f_new
        aep[:] = a_new
        pep[:] = p_new
        made[0] = True
    min_clear, speed_most, min_margin = lims
    rot, tr, side, lens, com_links, mass, pairs, rad, mc, total = lc
    stride = np.empty((ns, 6))
    stride_ok = np.empty(ns, np.bool_)
    for j in range(ns):
        top = -math.inf
        for i in range(6):
            dx, dy = aep[j, i, 0] - pep[j, i, 0], aep[j, i, 1] - pep[j, i, 1]
            stride[j, i] = math.sqrt(dx * dx + dy * dy)
            top = max(top, stride[j, i])
        stride_ok[j] = top <= stride_max + 1e-9
    # the level-frame feet (xy), and polygon_margin's tolerances from the largest stance
    # coordinate of every candidate (as the numpy path's batch has it)
    fl = np.empty((ns, kn, 6, 2))
    f_max = 0.0
    for j in range(ns):
        for k in range(kn):
            for i in range(6):
                x, y, z = feet[j, k, i, 0], feet[j, k, i, 1], feet[j, k, i, 2]
                fl[j, k, i, 0] = (x * rot_lb[0, 0] + y * rot_lb[0, 1]) + z * rot_lb[0, 2]
                fl[j, k, i, 1] = (x * rot_lb[1, 0] + y * rot_lb[1, 1]) + z * rot_lb[1, 2]
                if stance[k, i]:
                    f_max = max(f_max, abs(fl[j, k, i, 0]), abs(fl[j, k, i, 1]))
    thr, tol = _tolerances(f_max)
    reach = np.zeros((ns, kn, 6), np.bool_)
    clear = np.full((ns, kn, 4), math.inf)
    speed = np.zeros((ns, 18))
    margin = np.full((ns, kn), -math.inf)
    feasible = np.zeros(ns, np.bool_)
    q = np.empty((kn, 6, 3))
    pts = np.empty((6, 4, 3))
    com = np.empty((kn, 3))
    idx = np.empty(6, np.int64)
    edges = np.empty((36, 6))
    for j in range(ns):
        # with `first`: the first candidate's figures up to its reason's (`limit` names
        # it), the last's all (its margin is reported when none is feasible), the others'
        # up to their first failing check
        last = not first or (explain and j == ns - 1)
        j0 = explain and j == 0
        if first and j > 0 and not stride_ok[j]:
            continue
        # a candidate of which `limit` reads only whether it is feasible stops at the
        # first pair of samples whose joint speed is too high: its IK need not go on
        brief = first and not (last or j0)
        ok, too_fast = True, False
        for k in range(kn):
            if k >= ik_n[j]:  # not in the memo yet
                for i in range(6):
                    a1, a2, a3, code_m[j, k, i] = _ik_foot(feet[j, k, i], i, es, True, ik)
                    q_m[j, k, i, 0], q_m[j, k, i, 1], q_m[j, k, i, 2] = a1, a2, a3
                ik_n[j] = k + 1
            for i in range(6):
                for a in range(3):
                    q[k, i, a] = q_m[j, k, i, a]
                reach[j, k, i] = code_m[j, k, i] == 0
                ok = ok and code_m[j, k, i] == 0
            if not ok and first:  # the reason names the first point out of reach
                break
            if brief and k > 0:
                for i in range(6):
                    for a in range(3):
                        too_fast = too_fast or abs(q[k, i, a] - q[k - 1, i, a]) / dt > speed_most
                if too_fast:
                    break
        if too_fast or not (ok and stride_ok[j]):
            continue
        fast = 0.0
        for i in range(6):
            for a in range(3):
                top = 0.0
                for k in range(kn):
                    v = abs(q[(k + 1) % kn, i, a] - q[k, i, a]) / dt
                    top = max(top, v)
                speed[j, 3 * i + a] = top
                fast = max(fast, top)
        good = fast <= speed_most
        if not (good or last or j0):
            continue
        for k in range(kn):
            if k >= fig_n[j]:  # not in the memo yet
                _pose_figures(
                    q[k], rot, tr, side, lens, com_links, mass, pairs, rad, mc, total, pts,
                    clear_m[j, k], com_m[j, k],
                )  # fmt: skip
                fig_n[j] = k + 1
            clear[j, k, :] = clear_m[j, k, :]
            com[k, :] = com_m[j, k, :]
            for m in range(4):
                good = good and clear[j, k, m] >= min_clear
            if not (good or last or j0):
                break
        if not (good or last):
            continue
        for k in range(kn):
            x, y, z = com[k, 0], com[k, 1], com[k, 2]
            cx = (x * rot_lb[0, 0] + y * rot_lb[0, 1]) + z * rot_lb[0, 2]
            cy = (x * rot_lb[1, 0] + y * rot_lb[1, 1]) + z * rot_lb[1, 2]
            margin[j, k] = _margin_pose(cx, cy, fl[j, k], stance[k], thr, tol, idx, edges)
            good = good and margin[j, k] >= min_margin
            if not (good or last or j0):
                break
        feasible[j] = good
        if first and good:
            break
    return feasible, reach, feet, stride, stride_ok, clear, speed, margin


def cycle_feet(n, tw, tau, stance, ease, zextra, stance_z, b, c, t_st):
    """`_cycle_feet` (arrays made contiguous, the figures floats)."""
    return _cycle_feet(
        *(_c(a) for a in (n, tw, tau)),
        _c(stance, np.bool_),
        *(_c(a) for a in (ease, zextra)),
        *(float(v) for v in (stance_z, b, c, t_st)),
    )


def scan(cyc: tuple, tw, stride_max, rot_lb, dt, lims, first, explain, es, ik, lc, memo) -> tuple:
    """`_scan`, in the one compiled signature `first_call_s` loads: cyc (n (6, 3), tau,
    stance (bool), ease, zextra (K, 6), zbc (4,)) contiguous and writeable, rot_lb (3, 3);
    memo from `scan_memo` for these twists and this cycle (filled in by the call)."""
    lims = tuple(float(v) for v in lims)
    tw, rot_lb, stride_max, dt = _c(tw), _c(rot_lb), float(stride_max), float(dt)
    first, explain = bool(first), bool(explain)
    return _scan(cyc, tw, stride_max, rot_lb, dt, lims, first, explain, es, ik, lc, memo)


def scan_memo(ns: int, kn: int, reuse: tuple | None = None) -> tuple:
    """An empty memo for `scan` of ns twists over kn samples: `reuse`'s arrays emptied (a
    memo dropped, of that shape: nothing of it is read once its counts are 0), else new."""
    if reuse is not None and reuse[1].shape[:2] == (ns, kn):
        made, ik_n, fig_n = reuse[0], reuse[6], reuse[9]
        made[0] = False
        ik_n[:] = 0
        fig_n[:] = 0
        return reuse
    return (
        np.zeros(1, np.bool_),  # the feet made
        np.empty((ns, kn, 6, 3)),  # the cycle's feet, touchdown and liftoff points
        np.empty((ns, 6, 3)),
        np.empty((ns, 6, 3)),
        np.empty((ns, kn, 6, 3)),  # the IK of the samples [0, ik_n) of each twist
        np.empty((ns, kn, 6), np.int64),
        np.zeros(ns, np.int64),
        np.empty((ns, kn, 4)),  # the clearance and CoM of the samples [0, fig_n)
        np.empty((ns, kn, 3)),
        np.zeros(ns, np.int64),
    )


def leg_figures(q: np.ndarray, consts: tuple) -> tuple[np.ndarray, np.ndarray]:
    """`_leg_figures` on finite q (B, 6, 3) (made contiguous); consts as stability builds
    them (`stability.leg_consts()`)."""
    return _leg_figures(_c(q), *consts)


def com_one(q: np.ndarray, consts: tuple) -> np.ndarray | None:
    """`_com_one` of q (18,) (made contiguous); None where q is not finite."""
    com, finite = _com_one(_c(q), consts)
    return com if finite else None


def leg_fk(q: np.ndarray, signs: np.ndarray, lens: np.ndarray) -> np.ndarray | None:
    """`_fk` of q (18,) (made contiguous); None where q is not finite."""
    out, finite = _fk(_c(q), signs, lens)
    return out if finite else None


def leg_ik(feet: np.ndarray, es: float, check: bool, consts: tuple):
    """`_ik` on body-frame feet (N, 6, 3) (made contiguous); consts: kinematics.ik_consts()."""
    return _ik(_c(feet), float(es), bool(check), consts)


def _c(a, dtype=np.float64) -> np.ndarray:
    """a as a kernel takes it: a C-contiguous, writeable array of dtype (one compiled
    signature: numba types read-only and strided arrays apart), a itself if it is one
    (np.require's checks cost more than most kernels' work here)."""
    if type(a) is np.ndarray and a.dtype == dtype:
        f = a.flags
        if f.c_contiguous and f.writeable:
            return a
    return np.array(a, dtype=dtype, order="C")


def margin_one(x: np.ndarray, f: np.ndarray, c: np.ndarray) -> float | None:
    """`_margin_one` (x, f float, c bool, made contiguous); None where a point or a
    contact foot is not finite."""
    m = _margin_one(_c(x), _c(f), _c(c, np.bool_))
    return None if m != m else m


def carry_reach(feet: np.ndarray, tw, tau, ta: float, es: float, ik: tuple):
    """`_carry_reach` (arrays made contiguous, the figures floats)."""
    return _carry_reach(_c(feet), _c(tw), _c(tau), float(ta), float(es), ik)


def polygon_margins(x: np.ndarray, f: np.ndarray, c: np.ndarray) -> np.ndarray | None:
    """The kernel on x (B, 2), f (B, n, 2) and bool c (B, n) (made contiguous); None
    where a point or a contact foot is not finite."""
    # contiguous and writeable: one compiled signature (numba types read-only apart)
    out, finite = _polygon_margins(_c(x), _c(f), _c(c, np.bool_))
    return out if finite else None


def first_call_s() -> dict[str, float]:
    """Compile or load every kernel (then `ready`): the seconds each one's first call took
    in this process, for the benchmarks; {} without numba."""
    global ready
    if not AVAILABLE:
        return {}
    with _loading:
        out = _first_calls()
    ready = True
    return out


def warm_up(on_ready=None) -> threading.Thread | None:
    """`first_call_s` on a daemon thread (the gait service at its start: the imports and
    the cache overlap the rest of the stack's start, and no tick waits for them);
    `on_ready(seconds)` is called when done. None without numba. A cache older than this
    file is compiled first by a child process: compiling holds a process's GIL for
    seconds at a time, which would starve the ticks (in lockstep past the sim's wait)."""
    if not AVAILABLE:
        return None

    def load() -> None:
        if not cache_current():
            subprocess.run(
                [sys.executable, "-c", "from ragno.robot import kernels; kernels.first_call_s()"],
                stdout=subprocess.DEVNULL,
                check=False,
            )
        took = first_call_s()
        if on_ready is not None:
            on_ready(took)

    th = threading.Thread(target=load, daemon=True, name="kernels-warm-up")
    th.start()
    return th


_ENTRIES = ("_polygon_margins", "_ik", "_leg_figures", "_cycle_feet", "_scan", "_margin_one")
_ENTRIES += ("_carry_reach", "_com_one", "_fk")  # `_first_calls`'


def cache_current() -> bool:
    """Each kernel `first_call_s` calls has a numba cache index (`__pycache__` beside this
    file, named by the function and its line) that records this file's SHA-256, numba's
    test of a fresh cache: loading them will not compile."""
    src = Path(__file__)
    digest = hashlib.sha256(src.read_bytes()).digest()
    tag = "py{}{}".format(*sys.version_info[:2])
    for name in _ENTRIES:
        line = _KERNELS[name].__code__.co_firstlineno
        try:
            index = (src.parent / "__pycache__" / f"kernels.{name}-{line}.{tag}.nbi").read_bytes()
        except OSError:
            return False
        if digest not in index:
            return False
    return True


def _first_calls() -> dict[str, float]:
    t0 = time.perf_counter()
    import numba  # noqa: F401 - timed apart: most of a cached load is this import

    out = {"import_numba": round(time.perf_counter() - t0, 3)}
    _compile()
    t0 = time.perf_counter()
    polygon_margins(np.zeros((1, 2)), np.eye(3, 2)[None], np.ones((1, 3), bool))
    out["polygon_margins"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    from ragno.robot import kinematics  # its constants (it imports this module)

    leg_ik(np.ones((1, 6, 3)), -1.0, True, kinematics.ik_consts())
    leg_fk(np.zeros(18), np.ones(6), np.ones(4))
    out["leg_ik"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    from ragno.robot import stability  # its constants (it imports this module)

    leg_figures(np.zeros((1, 6, 3)), stability.leg_consts())
    com_one(np.zeros(18), stability.leg_consts())
    out["leg_figures"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    z = np.zeros((1, 6))
    cycle_feet(np.zeros((6, 3)), np.zeros((1, 3)), z, z > 0, z, z, 0.0, 0.0, 0.0, 1.0)
    out["cycle_feet"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    cyc = (np.zeros((6, 3)), z, z > 0, z, z, np.zeros(4))
    lims = (0.0, 1.0, 0.0)
    ik, lc = kinematics.ik_consts(), stability.leg_consts()
    memo = scan_memo(1, 1)
    scan(cyc, np.zeros((1, 3)), 0.1, np.eye(3), 0.02, lims, True, True, -1.0, ik, lc, memo)
    out["scan"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    margin_one(np.zeros(3), np.eye(6, 3), np.ones(6, bool))
    carry_reach(np.ones((6, 3)), np.zeros(3), np.zeros(6), 0.1, -1.0, ik)
    out["guard"] = round(time.perf_counter() - t0, 3)
    return out
