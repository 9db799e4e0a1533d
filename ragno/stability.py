"""Static stability (support polygon, CoM, margin) and adjacent-leg collision checks for Ragno."""

from __future__ import annotations

import numpy as np

from ragno.kinematics import body_transform, mdh_transforms
from ragno.robot import ADJACENT_LEGS, LEG_NAMES, ROBOT, SIDES, leg_base_transforms, link_inertial

_BASES = leg_base_transforms()  # (6, 4, 4) body <- leg base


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


def _point_segment_distance(x, a, b):
    ab = b - a
    den = np.sum(ab * ab, axis=-1)
    t = np.clip(np.sum((x - a) * ab, axis=-1) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[..., None] * ab), axis=-1)


def polygon_margin(point, feet, contact=None) -> np.ndarray:
    """Signed distance (...,) of ground point(s) to the support polygon of the contact feet.

    point: (..., 2+) (x, y used); feet: (..., n, 2+); contact: (..., n) bool, default all.
    Positive inside (distance to the nearest edge: the static stability margin), negative
    outside (minus the distance to the polygon), 0 on the boundary. Fewer than 3 contact
    feet: -inf (no support area: statically unstable whatever the CoM does). Three or more
    collinear feet: a zero-area polygon, so the margin is <= 0.
    Vectorised: the hull edges are the ordered contact pairs (i, j) with every contact
    foot on or left of i -> j, which for n <= 6 feet is cheaper than a hull per pose.
    """
    x = np.asarray(point, dtype=float)[..., :2]
    f = np.asarray(feet, dtype=float)[..., :2]
    n = f.shape[-2]
    c = np.ones(f.shape[:-1], dtype=bool) if contact is None else np.asarray(contact, bool)
    c = np.broadcast_to(c, f.shape[:-1])
    shape = np.broadcast_shapes(x.shape[:-1], f.shape[:-2], c.shape[:-1])
    x = np.broadcast_to(x, shape + (2,))
    c = np.broadcast_to(c, shape + (n,))
    # feet out of contact may be NaN (e.g. a swing leg's failed IK): they must not count
    f = np.where(c[..., None], np.broadcast_to(f, shape + (n, 2)), 0.0)
    ii, jj = np.array([(i, j) for i in range(n) for j in range(n) if i != j]).T
    a, b = f[..., ii, :], f[..., jj, :]  # (..., m, 2)
    e = b - a
    length = np.linalg.norm(e, axis=-1)
    scale = max(float(np.max(np.abs(f), initial=0.0)), 1e-9)
    # side[..., m, k]: cross(e, f_k - a) >= 0 means foot k is left of (or on) edge m
    rel = f[..., None, :, :] - a[..., :, None, :]
    side = e[..., :, None, 0] * rel[..., 1] - e[..., :, None, 1] * rel[..., 0]
    left = (side >= -1e-12 * scale * scale) | ~c[..., None, :]
    edge = c[..., ii] & c[..., jj] & np.all(left, axis=-1) & (length > 1e-12 * scale)
    rx = x[..., None, :] - a
    line = (e[..., 0] * rx[..., 1] - e[..., 1] * rx[..., 0]) / np.where(edge, length, 1.0)
    inside_d = np.min(np.where(edge, line, np.inf), axis=-1)
    seg = _point_segment_distance(x[..., None, :], a, b)
    outside_d = np.min(np.where(edge, seg, np.inf), axis=-1)
    margin = np.where(inside_d >= 0, inside_d, -outside_d)
    ncontact = np.sum(c, axis=-1)
    margin = np.where(ncontact >= 3, margin, -np.inf)
    # 3+ contacts but all on one point: no edge at all
    margin = np.where(np.isinf(inside_d) & (ncontact >= 3), -np.inf, margin)
    return margin


# ------------------------------------------------------------------- centre of mass
def center_of_mass(q18, body_pose=None) -> np.ndarray:
    """Whole-robot CoM (..., 3): body frame, or world if body_pose (..., 6) is given."""
    q = np.asarray(q18, dtype=float)
    if q.shape[-1] != 18:
        raise ValueError(f"q18 must have shape (..., 18), got {q.shape}")
    q = q.reshape(q.shape[:-1] + (6, 3))
    total = ROBOT.body.mass * np.asarray(ROBOT.body.com)
    mass = ROBOT.body.mass
    for i, side in enumerate(SIDES):
        t = _BASES[i] @ mdh_transforms(q[..., i, :], side, cumulative=True)  # (..., 4, 4, 4)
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


def stability_margin(body_pose, q18, contact=None) -> np.ndarray:
    """Static stability margin (...,), m: CoM ground projection vs the support polygon.

    Feet and CoM from the body pose (..., 6) and joints (..., 18); contact (..., 6) bool
    (default: all six). See `polygon_margin` for the sign and the < 3 feet case (-inf).
    """
    from ragno.kinematics import robot_fk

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
    q = q.reshape(q.shape[:-1] + (6, 3))
    out = np.empty(q.shape[:-1] + (4, 3))
    for i, side in enumerate(SIDES):
        t = _BASES[i] @ mdh_transforms(q[..., i, :], side, cumulative=True)
        out[..., i, :, :] = t[..., :, :3, 3]  # frame 1 origin = frame 0 origin (a0 = d1 = 0)
    return out


def segment_distance(p0, p1, q0, q1) -> np.ndarray:
    """Minimum distance (...,) between segments p0-p1 and q0-q1 (..., 3), vectorised.

    Closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9),
    including the degenerate (point) segments.
    """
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
    # s on the first segment: clamp the unconstrained solution (0 for parallel segments)
    nonpar = denom > 1e-12 * a * e
    s = np.where(nonpar, (b * f - c * e) / np.where(nonpar, denom, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    t = (b * s + f) / safe_e
    # t out of [0, 1]: clamp it and recompute s for the clamped t
    t_c = np.clip(t, 0.0, 1.0)
    s = np.where((t < 0) | (t > 1), np.clip((b * t_c - c) / safe_a, 0.0, 1.0), s)
    t = t_c
    # degenerate segments
    s = np.where(a <= tiny, 0.0, s)
    t = np.where(e <= tiny, 0.0, np.where(a <= tiny, np.clip(f / safe_e, 0.0, 1.0), t))
    s = np.where((e <= tiny) & (a > tiny), np.clip(-c / safe_a, 0.0, 1.0), s)
    cp = p0 + s[..., None] * d1
    cq = q0 + t[..., None] * d2
    return np.linalg.norm(cp - cq, axis=-1)


ADJACENT_PAIR_NAMES = tuple(f"{LEG_NAMES[a]}-{LEG_NAMES[b]}" for a, b in ADJACENT_LEGS)


def adjacent_leg_clearance(q18) -> np.ndarray:
    """(..., 4) surface clearance, m, between the link capsules of neighbouring legs.

    Pairs in ADJACENT_LEGS order (lf-lm, lm-lr, rf-rm, rm-rr); each value is the minimum
    over the 3x3 link pairs of segment distance minus both capsule radii
    (ROBOT.link_radius). Negative: the capsules overlap.
    """
    pts = leg_points(q18)
    rad = np.asarray(ROBOT.link_radius)
    out = []
    for la, lb in ADJACENT_LEGS:
        pa, pb = pts[..., la, :, :], pts[..., lb, :, :]  # (..., 4, 3)
        ja, jb = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        ja, jb = ja.ravel(), jb.ravel()
        dist = segment_distance(
            pa[..., ja, :], pa[..., ja + 1, :], pb[..., jb, :], pb[..., jb + 1, :]
        ) - (rad[ja] + rad[jb])
        out.append(np.min(dist, axis=-1))
    return np.stack(out, axis=-1)


def legs_collide(q18, clearance: float = 0.0) -> np.ndarray:
    """Boolean (...,): some pair of neighbouring legs is closer than `clearance` m."""
    return np.any(adjacent_leg_clearance(q18) < clearance, axis=-1)
