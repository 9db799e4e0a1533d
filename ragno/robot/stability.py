"""Static stability (support polygon, CoM, margin) and adjacent-leg collision checks for Ragno."""

from __future__ import annotations

import functools
import math

import numpy as np

from ragno.robot import kernels
from ragno.robot.geometry import (
    ADJACENT_LEGS,
    BASE_TRANSFORMS,
    LEG_NAMES,
    ROBOT,
    SIDES,
    link_inertial,
)
from ragno.robot.kinematics import L1, L2, L3, D, body_transform

_BASES = BASE_TRANSFORMS  # (6, 4, 4) body <- leg base (read-only)


# --------------------------------------------------------------------- support polygon
def support_polygon(feet, contact=None) -> np.ndarray:
    """Convex hull (k, 2), counter-clockwise, of the contact feet of ONE pose.

    feet: (n, 2) or (n, 3) ground-plane points (world x, y; z is dropped: the ground is
    the world xy plane, gravity along -z). contact: (n,) bool, default all. Collinear
    points on an edge are dropped; fewer than 3 distinct points give what is left.
    """
    pts = np.asarray(feet, dtype=float)[..., :2]
    if contact is not None:
        pts = pts[np.asarray(contact, dtype=bool)]
    pts = np.unique(pts, axis=0)  # sorted by x then y: what the monotone chain needs
    if len(pts) < 3:
        return pts

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[np.ndarray] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


_PAIRS: dict[int, tuple[np.ndarray, np.ndarray]] = {}
# Elements per temporary array in the batched loops below: big batches go in slices of
# this size (48 KB), which stay in cache and reuse freed memory; larger temporaries come
# from fresh pages whose faults cost more than the arithmetic.
_CHUNK = 6144
_FLOAT_PATH_POSES = 4  # up to this many poses in plain Python floats (the guard's tick)
_ALL_AT_ONCE = 4096  # side tests (poses x edges x feet) done in one numpy expression


def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The ordered pairs (i, j), i != j, of n feet as index arrays (built once per n)."""
    if n not in _PAIRS:
        ij = np.array([(i, j) for i in range(n) for j in range(n) if i != j], dtype=np.intp)
        _PAIRS[n] = (ij[:, 0].copy(), ij[:, 1].copy()) if len(ij) else (ij[:0, 0], ij[:0, 0])
    return _PAIRS[n]


def polygon_margin(point, feet, contact=None) -> np.ndarray:
    """Signed distance (...,) of ground point(s) to the support polygon of the contact feet.

    point: (..., 2+) (x, y used); feet: (..., n, 2+); contact: (..., n) bool, default all.
    Positive inside (distance to the nearest edge: the static stability margin), negative
    outside (minus the distance to the polygon), 0 on the boundary. Fewer than 3 contact
    feet: -inf (no support area: statically unstable whatever the CoM does). Three or more
    collinear feet: a zero-area polygon, so the margin is <= 0.
    Vectorised: the hull edges are the ordered contact pairs (i, j) with every contact
    foot on or left of i -> j, which for n <= 6 feet is cheaper than a hull per pose.
    With numba (`ragno.robot.kernels`), finite poses go to its compiled loop: the same bits.
    """
    if kernels.ready:
        fast = _compiled(point, feet, contact)
        if fast is not None:
            return fast
    few = _few_poses(point, feet, contact)
    if few is not None:
        return few
    x = np.asarray(point, dtype=float)[..., :2]
    f = np.asarray(feet, dtype=float)[..., :2]
    n = f.shape[-2]
    c = np.ones(f.shape[:-1], dtype=bool) if contact is None else np.asarray(contact, bool)
    c = np.broadcast_to(c, f.shape[:-1])
    shape = np.broadcast_shapes(x.shape[:-1], f.shape[:-2], c.shape[:-1])
    # One flat batch (B,) and x/y as separate arrays: every step below is then a plain
    # elementwise operation on (B, pairs[, feet]) arrays, the same arithmetic as before.
    nb = math.prod(shape)
    xb = np.broadcast_to(x, shape + (2,)).reshape(nb, 2)
    c = np.broadcast_to(c, shape + (n,)).reshape(nb, n)
    # feet out of contact may be NaN (e.g. a swing leg's failed IK): they must not count
    f = np.where(c[..., None], np.broadcast_to(f, shape + (n, 2)).reshape(nb, n, 2), 0.0)
    scale = max(float(np.max(np.abs(f), initial=0.0)), 1e-9)
    f0, f1 = f[..., 0], f[..., 1]  # (B, n)
    if nb and (c[1:] == c[0]).all():
        # The same feet down in every pose (the guard's look-ahead): only they can make
        # an edge or fail a side test, so the rest are dropped (5 of 30 pairs for 3).
        keep = np.flatnonzero(c[0])
        if len(keep) < 3:
            return np.full(shape, -np.inf)
        f0, f1, c, n = f0[:, keep], f1[:, keep], c[:, keep], len(keep)
        if (
            nb <= _FLOAT_PATH_POSES
            and np.isfinite(f0).all()
            and np.isfinite(f1).all()
            and np.isfinite(xb).all()
        ):
            # one pose a tick (the guard): plain floats, the same operations, none of
            # numpy's per-call overhead on arrays this small
            return np.array(
                [
                    _margin_floats(
                        float(xb[b, 0]), float(xb[b, 1]), f0[b].tolist(), f1[b].tolist(), scale
                    )
                    for b in range(nb)
                ]
            ).reshape(shape)
    x0, x1 = xb[:, 0:1], xb[:, 1:2]  # (B, 1)
    ii, jj = _pairs(n)
    step = max(1, _CHUNK // max(1, len(ii)))
    if nb <= step:
        return _margin_rows(x0, x1, f0, f1, c, scale, ii, jj).reshape(shape)
    out = np.empty(nb)
    for r in range(0, nb, step):
        rows = slice(r, r + step)
        out[rows] = _margin_rows(x0[rows], x1[rows], f0[rows], f1[rows], c[rows], scale, ii, jj)
    return out.reshape(shape)


def _compiled(point, feet, contact) -> np.ndarray | None:
    """polygon_margin by `kernels.polygon_margins`, broadcast as the numpy path does; None
    for what that path alone handles (non-finite poses, unusual shapes)."""
    x = np.asarray(point, dtype=float)
    f = np.asarray(feet, dtype=float)
    if x.ndim < 1 or x.shape[-1] < 2 or f.ndim < 2 or f.shape[-1] < 2:
        return None
    n = f.shape[-2]
    c = np.ones(f.shape[:-1], dtype=bool) if contact is None else np.asarray(contact, bool)
    if c.ndim < 1 or c.shape[-1] != n:
        return None
    if x.ndim == 1 and f.ndim == 2 and c.ndim == 1:  # one pose (the guard's): no broadcasting
        out = kernels.polygon_margins(x[None, :2], f[None, :, :2], c[None])
        return None if out is None else out.reshape(())
    try:
        shape = np.broadcast_shapes(x.shape[:-1], f.shape[:-2], c.shape[:-1])
    except ValueError:
        return None
    nb = math.prod(shape)
    xb = np.broadcast_to(x[..., :2], shape + (2,)).reshape(nb, 2)
    fb = np.broadcast_to(f[..., :2], shape + (n, 2)).reshape(nb, n, 2)
    cb = np.broadcast_to(c, shape + (n,)).reshape(nb, n)
    out = kernels.polygon_margins(xb, fb, cb)
    return None if out is None else out.reshape(shape)


def _few_poses(point, feet, contact) -> np.ndarray | None:
    """polygon_margin of up to _FLOAT_PATH_POSES poses sharing one contact set (the
    guard's every tick: one pose, or a few look-aheads) with finite feet and points, in
    Python floats without the general path's broadcasting; None for any other case. The
    same operations on the same numbers as that path's float branch, so the same bits."""
    if contact is None or not isinstance(feet, np.ndarray) or feet.ndim not in (2, 3):
        return None
    c = np.asarray(contact)
    x = np.asarray(point, dtype=float)
    if c.shape != feet.shape[-2:-1] or c.dtype != bool or x.ndim not in (1, 2):
        return None
    shape = np.broadcast_shapes(x.shape[:-1], feet.shape[:-2])
    nb = math.prod(shape)
    if not 0 < nb <= _FLOAT_PATH_POSES:
        return None
    keep = np.flatnonzero(c)
    if len(keep) < 3:
        return np.full(shape, -np.inf)
    f = feet[..., keep, :2].astype(float, copy=False).reshape(-1, len(keep), 2)
    xb = x[..., :2].reshape(-1, 2)
    if not (np.isfinite(f).all() and np.isfinite(xb).all()):
        return None
    # the largest contact coordinate; the general path's zeros for feet off the ground
    # cannot exceed it, and its 1e-9 floor is kept
    scale = max(float(np.max(np.abs(f))), 1e-9)
    pts, fl = xb.tolist(), f.tolist()
    out = []
    for b in range(nb):
        px, py = pts[b if len(pts) > 1 else 0]
        fb = fl[b if len(fl) > 1 else 0]
        out.append(_margin_floats(px, py, [p[0] for p in fb], [p[1] for p in fb], scale))
    return np.array(out).reshape(shape)


def _margin_floats(x0: float, x1: float, f0: list, f1: list, scale: float) -> float:
    """polygon_margin of one pose with all n >= 3 feet down and finite, in Python floats.

    Step for step the arithmetic of `_margin_rows` (IEEE doubles either way, so the
    same bits); a pair that fails a side test is dropped at the first foot that fails.
    """
    n = len(f0)
    thr, tol = -1e-12 * scale * scale, 1e-12 * scale
    inside, edges = math.inf, []
    for i in range(n):
        ax, ay = f0[i], f1[i]
        for j in range(n):
            if j == i:
                continue
            ex, ey = f0[j] - ax, f1[j] - ay
            length = math.sqrt(ex * ex + ey * ey)
            if not length > tol:
                continue
            for k in range(n):
                if not ex * (f1[k] - ay) - ey * (f0[k] - ax) >= thr:
                    break
            else:
                rx, ry = x0 - ax, x1 - ay
                inside = min(inside, (ex * ry - ey * rx) / length)
                edges.append((ax, ay, ex, ey, rx, ry))
    if not edges:
        return -math.inf
    if inside >= 0:
        return inside
    outside = math.inf
    for ax, ay, ex, ey, rx, ry in edges:
        den = ex * ex + ey * ey
        t = min(max((rx * ex + ry * ey) / (den if den > 0 else 1.0), 0.0), 1.0)
        d0, d1 = x0 - (ax + t * ex), x1 - (ay + t * ey)
        outside = min(outside, math.sqrt(d0 * d0 + d1 * d1))
    return -outside


def _margin_rows(x0, x1, f0, f1, c, scale: float, ii, jj) -> np.ndarray:
    """polygon_margin of B flat poses: point x0, x1 (B, 1), feet f0, f1 (B, n), contact
    c (B, n) bool, non-contact feet zeroed; scale as polygon_margin computed it."""
    n = f0.shape[-1]
    a0, a1 = f0[:, ii], f1[:, ii]  # (B, m) edge starts
    e0, e1 = f0[:, jj] - a0, f1[:, jj] - a1  # edge vectors
    length = np.sqrt(e0 * e0 + e1 * e1)  # = np.linalg.norm, bit for bit
    # side[b, m, k]: cross(e, f_k - a) >= 0 means foot k is left of (or on) edge m
    thr = -1e-12 * scale * scale
    if len(e0) * len(ii) * n <= _ALL_AT_ONCE:  # a few poses: all at once, fewest numpy calls
        side = e0[:, :, None] * (f1[:, None, :] - a1[:, :, None]) - e1[:, :, None] * (
            f0[:, None, :] - a0[:, :, None]
        )
        left = ((side >= thr) | ~c[:, None, :]).all(axis=-1)
    else:  # many: foot by foot, 1/n the memory, so the temporaries stay in cache
        left = np.ones(e0.shape, dtype=bool)
        for k in range(n):
            side = e0 * (f1[:, k : k + 1] - a1) - e1 * (f0[:, k : k + 1] - a0)
            left &= (side >= thr) | ~c[:, k : k + 1]
    edge = c[:, ii] & c[:, jj] & left & (length > 1e-12 * scale)
    rx0, rx1 = x0 - a0, x1 - a1
    line = (e0 * rx1 - e1 * rx0) / np.where(edge, length, 1.0)
    inside_d = np.where(edge, line, np.inf).min(axis=-1)
    margin = inside_d.copy()
    # the distance to the polygon only where the point is outside (rare for a CoM)
    out = np.flatnonzero(~(inside_d >= 0))
    if len(out):
        ab0, ab1, r0, r1 = e0[out], e1[out], rx0[out], rx1[out]
        den = ab0 * ab0 + ab1 * ab1
        t = np.clip((r0 * ab0 + r1 * ab1) / np.where(den > 0, den, 1.0), 0.0, 1.0)
        d0 = x0[out] - (a0[out] + t * ab0)
        d1 = x1[out] - (a1[out] + t * ab1)
        seg = np.sqrt(d0 * d0 + d1 * d1)
        margin[out] = -np.where(edge[out], seg, np.inf).min(axis=-1)
    ncontact = c.sum(axis=-1)
    margin = np.where(ncontact >= 3, margin, -np.inf)
    # 3+ contacts but all on one point: no edge at all
    return np.where(np.isinf(inside_d) & (ncontact >= 3), -np.inf, margin)


# ------------------------------------------------------------------- centre of mass
# Per leg (6,): side sign, the base rotation's entries and translation, and per link
# mass and centre of mass (right-leg link frames; the left mirror negates z), once.
_S = np.array([1.0 if side == "right" else -1.0 for side in SIDES])
_R = _BASES[:, :3, :3]  # body <- base: [[c, -+s, 0], [s, +-c, 0], [0, 0, +-1]]
_T = _BASES[:, :3, 3]
_LINK_MASS = tuple(link.mass for link in ROBOT.links)
_LINK_COM = [np.array([link_inertial(j, side).com for side in SIDES]).T for j in range(3)]


def _total_mass() -> float:
    mass = ROBOT.body.mass
    for side in SIDES:
        for j in range(3):
            mass += link_inertial(j, side).mass
    return mass


_TOTAL_MASS = _total_mass()


def _rotate(x, y, z):
    """Base-frame vectors (..., 6) per coordinate, rotated into the body frame.

    The base rotations have exact zeros (a yaw, then for left legs the flip about x),
    so only their non-zero terms are formed.
    """
    return (_R[:, 0, 0] * x + _R[:, 0, 1] * y, _R[:, 1, 0] * x + _R[:, 1, 1] * y, _R[:, 2, 2] * z)


def _to_body(out, x, y, z) -> None:
    """Base-frame points (..., 6) per coordinate -> body frame, into out (..., 6, 3)."""
    bx, by, bz = _rotate(x, y, z)
    out[..., 0], out[..., 1], out[..., 2] = bx + _T[:, 0], by + _T[:, 1], bz + _T[:, 2]


class _Legs:
    """The MD-H chain of all six legs in closed form, for joints q (..., 6, 3).

    `A1·A2·A3(·A4)` multiplied out (docs/kinematics.md; alpha_1 = s·pi/2, d4 = s·d):
    link frame 1 is Rz(q1); frames 2 and 3 are Rz(q1)·Rx(s·pi/2)·Rz(q2 [+ q3]) with
    origins at the hip pitch (l1 along x1) and the knee. Elementwise on (..., 6) arrays
    instead of 4x4 matrix products: the same numbers to round-off (1e-17 m), an order
    of magnitude fewer operations and small arrays (the stride limiter asks for 576
    poses at a time; fresh pages for big temporaries cost more than the arithmetic).
    """

    def __init__(self, q):
        q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
        self.c1, self.s1 = np.cos(q1), np.sin(q1)
        self.c2, self.s2 = np.cos(q2), np.sin(q2)
        q23 = q2 + q3
        self.c23, self.s23 = np.cos(q23), np.sin(q23)
        self.rho2 = L1 + L2 * self.c2  # knee: radial reach from the hip-yaw axis
        self.h2 = L2 * self.s2  # knee: height in the leg plane (right leg)

    def _in_plane(self, ct, st, com, rho0, h0):
        """Point com (3 x (6,)) of link frame 2 or 3 (angle ct, st in the leg plane,
        origin at radius rho0 and height h0 there) -> base frame x, y, z."""
        cx, cy, cz = com
        u = rho0 + (ct * cx - st * cy)  # radial, along the leg
        v = h0 + (st * cx + ct * cy)  # up in the leg plane (right leg)
        w = -_S * cz  # Rx(s pi/2) turns frame z into -s y1
        return self.c1 * u - self.s1 * w, self.s1 * u + self.c1 * w, _S * v

    def points(self) -> np.ndarray:
        """(..., 6, 4, 3) body-frame origins of MD-H frames 1..4 (hip yaw ... foot)."""
        c1, s1, rho2 = self.c1, self.s1, self.rho2
        rho = rho2 + L3 * self.c23
        h = self.h2 + L3 * self.s23
        out = np.empty(c1.shape + (4, 3))
        out[..., 0, :] = _T  # on the mount
        _to_body(out[..., 1, :], L1 * c1, L1 * s1, 0.0)
        _to_body(out[..., 2, :], rho2 * c1, rho2 * s1, _S * self.h2)
        _to_body(out[..., 3, :], c1 * rho + s1 * D, s1 * rho - c1 * D, _S * h)  # = leg_fk
        return out

    def mass_moment(self) -> np.ndarray:
        """(..., 3): the sum over legs and links of mass x link CoM, body frame."""
        c1, s1 = self.c1, self.s1
        cx, cy, cz = _LINK_COM[0]
        links = (
            (c1 * cx - s1 * cy, s1 * cx + c1 * cy, cz),  # coxa: Rz(q1)
            self._in_plane(self.c2, self.s2, _LINK_COM[1], L1, 0.0),
            self._in_plane(self.c23, self.s23, _LINK_COM[2], self.rho2, self.h2),
        )
        mx, my, mz = (
            sum(m * p[k] for m, p in zip(_LINK_MASS, links, strict=True)) for k in range(3)
        )
        bx, by, bz = _rotate(mx, my, mz)
        m = sum(_LINK_MASS)  # each leg's link masses, carried by its mount's position
        return np.stack(
            [
                (bx + m * _T[:, 0]).sum(axis=-1),
                (by + m * _T[:, 1]).sum(axis=-1),
                (bz + m * _T[:, 2]).sum(axis=-1),
            ],
            axis=-1,
        )


def center_of_mass(q18, body_pose=None) -> np.ndarray:
    """Whole-robot CoM (..., 3): body frame, or world if body_pose (..., 6) is given."""
    q = np.asarray(q18, dtype=float)
    if q.shape[-1] != 18:
        raise ValueError(f"q18 must have shape (..., 18), got {q.shape}")
    if body_pose is None and q.ndim == 1 and kernels.ready:  # one pose: every gait tick
        com = kernels.com_one(q, leg_consts())
        if com is not None:
            return com
    if body_pose is None:
        fast = _compiled_figures(q)
        if fast is not None:
            return fast[1]
    moment = _Legs(q.reshape(q.shape[:-1] + (6, 3))).mass_moment()
    com = (ROBOT.body.mass * np.asarray(ROBOT.body.com) + moment) / _TOTAL_MASS
    if body_pose is None:
        return com
    tb = body_transform(body_pose)
    return np.einsum("...ij,...j->...i", tb[..., :3, :3], com) + tb[..., :3, 3]


def stability_margin(body_pose, q18, contact=None) -> np.ndarray:
    """Static stability margin (...,), m: CoM ground projection vs the support polygon.

    Feet and CoM from the body pose (..., 6) and joints (..., 18); contact (..., 6) bool
    (default: all six). See `polygon_margin` for the sign and the < 3 feet case (-inf).
    """
    from ragno.robot.kinematics import robot_fk

    feet = robot_fk(body_pose, q18)
    com = center_of_mass(q18, body_pose)
    return polygon_margin(com, feet, contact)


# ------------------------------------------------------------------ leg collisions
def leg_points(q18) -> np.ndarray:
    """(..., 6, 4, 3) joint points of every leg in the body frame: hip yaw, hip pitch,
    knee, foot. Consecutive points are the link segments (coxa, femur, tibia)."""
    q = np.asarray(q18, dtype=float)
    if q.shape[-1] != 18:
        raise ValueError(f"q18 must have shape (..., 18), got {q.shape}")
    # frame 1 origin = frame 0 origin (a0 = d1 = 0)
    return _Legs(q.reshape(q.shape[:-1] + (6, 3))).points()


def _dot(u, v):
    # (u0 v0 + u1 v1) + u2 v2: the order np.sum(u * v, axis=-1) adds in, bit for bit
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _clip01(v):
    return np.minimum(np.maximum(v, 0.0), 1.0)  # np.clip(v, 0, 1) without its overhead


def _segment_distance(p0, p1, q0, q1):
    """segment_distance on coordinate-first arrays (3, ...): contiguous elementwise work."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f, c, b = _dot(d1, d1), _dot(d2, d2), _dot(d2, r), _dot(d1, r), _dot(d1, d2)
    tiny = 1e-18
    # Degenerate (point) segments are rare (never for the legs): without any, the
    # branches for them below select nothing and can be skipped.
    degenerate = not ((a > tiny).all() and (e > tiny).all())
    denom = a * e - b * b
    safe_a = np.where(a > tiny, a, 1.0) if degenerate else a
    safe_e = np.where(e > tiny, e, 1.0) if degenerate else e
    # s on the first segment: clamp the unconstrained solution (0 for parallel segments)
    nonpar = denom > 1e-12 * a * e
    s = np.where(nonpar, (b * f - c * e) / np.where(nonpar, denom, 1.0), 0.0)
    s = _clip01(s)
    t = (b * s + f) / safe_e
    # t out of [0, 1]: clamp it and recompute s for the clamped t
    t_c = _clip01(t)
    s = np.where((t < 0) | (t > 1), _clip01((b * t_c - c) / safe_a), s)
    t = t_c
    if degenerate:
        s = np.where(a <= tiny, 0.0, s)
        t = np.where(e <= tiny, 0.0, np.where(a <= tiny, _clip01(f / safe_e), t))
        s = np.where((e <= tiny) & (a > tiny), _clip01(-c / safe_a), s)
    dx = (p0 + s * d1) - (q0 + t * d2)
    return np.sqrt(_dot(dx, dx))


def segment_distance(p0, p1, q0, q1) -> np.ndarray:
    """Minimum distance (...,) between segments p0-p1 and q0-q1 (..., 3), vectorised.

    Closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9),
    including the degenerate (point) segments.
    """
    p0, p1, q0, q1 = (np.asarray(v, dtype=float) for v in (p0, p1, q0, q1))
    shape = np.broadcast_shapes(p0.shape, p1.shape, q0.shape, q1.shape)
    p0, p1, q0, q1 = (np.moveaxis(np.broadcast_to(v, shape), -1, 0) for v in (p0, p1, q0, q1))
    return _segment_distance(p0, p1, q0, q1)


ADJACENT_PAIR_NAMES = tuple(f"{LEG_NAMES[a]}-{LEG_NAMES[b]}" for a, b in ADJACENT_LEGS)

# The 4 x 9 link pairs of adjacent_leg_clearance as flat index arrays (pair-major, then
# link ja, then link jb: the order of the per-pair meshgrid) and their radius sums.
_JA, _JB = (g.ravel() for g in np.meshgrid(np.arange(3), np.arange(3), indexing="ij"))
_PAIR_LA = np.repeat([la for la, _ in ADJACENT_LEGS], 9)
_PAIR_LB = np.repeat([lb for _, lb in ADJACENT_LEGS], 9)
_PAIR_JA, _PAIR_JB = np.tile(_JA, len(ADJACENT_LEGS)), np.tile(_JB, len(ADJACENT_LEGS))
_RAD = np.asarray(ROBOT.link_radius)
_PAIR_RAD = np.tile(_RAD[_JA] + _RAD[_JB], len(ADJACENT_LEGS))


def adjacent_leg_clearance(q18) -> np.ndarray:
    """(..., 4) surface clearance, m, between the link capsules of neighbouring legs.

    Pairs in ADJACENT_LEGS order (lf-lm, lm-lr, rf-rm, rm-rr); each value is the minimum
    over the 3x3 link pairs of segment distance minus both capsule radii
    (ROBOT.link_radius). Negative: the capsules overlap.
    """
    fast = _compiled_figures(np.asarray(q18, dtype=float))
    if fast is not None:
        return fast[0]
    pts = leg_points(q18)
    shape = pts.shape[:-3]
    pts = np.moveaxis(pts.reshape((-1, 6, 4, 3)), -1, 0)  # (3, B, 6, 4)
    out = np.empty((pts.shape[1], len(ADJACENT_LEGS)))
    # All 36 segment pairs in one call, x, y, z first (contiguous per coordinate), in
    # slices of poses small enough that the temporaries stay in cache and off fresh
    # pages: twice as fast as one pass over the limiter's 576 poses.
    step = max(1, _CHUNK // len(_PAIR_RAD))
    for r in range(0, pts.shape[1], step):
        p = pts[:, r : r + step]
        dist = (
            _segment_distance(
                p[..., _PAIR_LA, _PAIR_JA],
                p[..., _PAIR_LA, _PAIR_JA + 1],
                p[..., _PAIR_LB, _PAIR_JB],
                p[..., _PAIR_LB, _PAIR_JB + 1],
            )
            - _PAIR_RAD
        )
        out[r : r + step] = dist.reshape(dist.shape[:-1] + (len(ADJACENT_LEGS), 9)).min(axis=-1)
    return out.reshape(shape + (len(ADJACENT_LEGS),))


@functools.cache
def leg_consts() -> tuple:
    """The robot's constants as `kernels.leg_figures` takes them (built once)."""
    rot = np.stack([_R[:, 0, 0], _R[:, 0, 1], _R[:, 1, 0], _R[:, 1, 1], _R[:, 2, 2]], axis=-1)
    pairs = np.stack([_PAIR_LA, _PAIR_JA, _PAIR_LB, _PAIR_JB], axis=-1).astype(np.int64)
    mass = np.array([*_LINK_MASS, sum(_LINK_MASS)])
    mc = ROBOT.body.mass * np.asarray(ROBOT.body.com, dtype=float)
    lens = np.array([L1, L2, L3, D], dtype=float)
    com_links = np.stack(_LINK_COM).astype(float)
    return tuple(
        np.ascontiguousarray(a, dtype=float) if a.dtype != np.int64 else np.ascontiguousarray(a)
        for a in (rot, np.asarray(_T, float), np.asarray(_S, float), lens, com_links, mass, pairs)
    ) + (np.asarray(_PAIR_RAD, float).copy(), mc, float(_TOTAL_MASS))


def _compiled_figures(q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(clearance (..., 4), CoM (..., 3)) of q (..., 18) by `kernels.leg_figures` (the same
    bits as adjacent_leg_clearance and center_of_mass), None when the kernels are not in
    or q is not finite (the numpy paths' NaN rules are not repeated there)."""
    if not kernels.ready or q.ndim < 1 or q.shape[-1] != 18 or not np.isfinite(q).all():
        return None
    shape = q.shape[:-1]
    clear, com = kernels.leg_figures(q.reshape(-1, 6, 3), leg_consts())
    return clear.reshape(shape + (4,)), com.reshape(shape + (3,))


def clearance_and_com(q18) -> tuple[np.ndarray, np.ndarray]:
    """adjacent_leg_clearance and center_of_mass (body frame) of q (..., 18) at once (one
    compiled pass when the kernels are in)."""
    q = np.asarray(q18, dtype=float)
    fast = _compiled_figures(q)
    if fast is not None:
        return fast
    return adjacent_leg_clearance(q), center_of_mass(q)


def legs_collide(q18, clearance: float = 0.0) -> np.ndarray:
    """Boolean (...,): some pair of neighbouring legs is closer than `clearance` m."""
    return np.any(adjacent_leg_clearance(q18) < clearance, axis=-1)
