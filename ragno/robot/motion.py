"""The body's motion from its stance feet: rigid fits of foot points (Kabsch), as the leg
odometry and the tests use them."""

from __future__ import annotations

import numpy as np

from ragno.robot.geometry import LEG_NAMES


def rigid_fit(p_from, p_to, weights=None, planar: bool = False) -> np.ndarray:
    """Least-squares rigid transform T (..., 4, 4) with p_to ≈ T·p_from (Kabsch).

    p_from, p_to: (..., k, 3). weights (..., k) (0 drops a point, e.g. swing legs).
    ``planar=True`` fits only x, y and yaw (z and tilt untouched): the 2-D Kabsch.
    """
    a = np.asarray(p_from, dtype=float)
    b = np.asarray(p_to, dtype=float)
    if a.shape != b.shape or a.shape[-1] != 3:
        raise ValueError(f"point sets must both be (..., k, 3), got {a.shape} and {b.shape}")
    w = (
        np.ones(a.shape[:-1])
        if weights is None
        else np.broadcast_to(np.asarray(weights, dtype=float), a.shape[:-1])
    )
    wsum = w.sum(axis=-1, keepdims=True)
    if np.any(wsum <= 0):
        raise ValueError("rigid_fit needs at least one point with positive weight")
    dims = 2 if planar else 3
    ca = (w[..., None] * a).sum(-2) / wsum
    cb = (w[..., None] * b).sum(-2) / wsum
    ac, bc = a - ca[..., None, :], b - cb[..., None, :]
    h = np.einsum("...k,...ki,...kj->...ij", w, ac[..., :dims], bc[..., :dims])
    u, _, vt = np.linalg.svd(h)
    det = np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2))
    fix = np.ones(h.shape[:-1])
    fix[..., -1] = np.sign(det) + (det == 0)  # no reflections
    r_d = np.swapaxes(vt, -1, -2) @ (fix[..., :, None] * np.swapaxes(u, -1, -2))
    r = np.broadcast_to(np.eye(3), a.shape[:-2] + (3, 3)).copy()
    r[..., :dims, :dims] = r_d
    t = cb - np.einsum("...ij,...j->...i", r, ca)
    if planar:
        t[..., 2] = 0.0
    out = np.zeros(a.shape[:-2] + (4, 4))
    out[..., :3, :3], out[..., :3, 3], out[..., 3, 3] = r, t, 1.0
    return out


def body_motion_from_feet(feet_before, feet_after, contact=None, planar: bool = False):
    """Body displacement (..., 4, 4) from the stance feet's motion in the body frame.

    The paper's "the tip moves right, so the hip (body) moves left": stance feet stay put
    in the world, so if their body-frame points go from `feet_before` to `feet_after`
    (..., k, 3), the body moved by the inverse of the feet's rigid motion. The result is
    the new body frame expressed in the old one (old_body <- new_body). `contact` (..., k)
    masks the stance feet.
    """
    t = rigid_fit(feet_before, feet_after, weights=contact, planar=planar)
    inv = np.zeros_like(t)
    r = t[..., :3, :3]
    inv[..., :3, :3] = np.swapaxes(r, -1, -2)
    inv[..., :3, 3] = -np.einsum("...ji,...j->...i", r, t[..., :3, 3])
    inv[..., 3, 3] = 1.0
    return inv


def planar_motion_from_feet(feet_before: np.ndarray, feet_after: np.ndarray) -> tuple:
    """(dx, dy, dyaw): `transform_to_xyyaw(body_motion_from_feet(a, b, planar=True))` for
    one set of k (1..6) feet (k, 3), to the bit, at a tenth of its cost (the leg
    odometry's fit, every tick): the sums in Python floats in numpy's order (its reduction
    over k and einsum's accumulation from zero), the SVD and the rotation's product by
    numpy itself on the same arrays, the reflection test on the determinant's sign alone.
    tests/test_kinematics.py checks it against the general fit."""
    a = feet_before.tolist()
    b = feet_after.tolist()
    k = len(a)
    if not 1 <= k <= len(LEG_NAMES) or len(b) != k:  # the general fit beyond what is checked
        general = body_motion_from_feet(feet_before, feet_after, planar=True)
        return tuple(transform_to_xyyaw(general).tolist())
    ca = [_seq_sum([p[j] for p in a]) / k for j in range(3)]
    cb = [_seq_sum([p[j] for p in b]) / k for j in range(3)]
    ac = [[p[j] - ca[j] for j in range(2)] for p in a]
    bc = [[p[j] - cb[j] for j in range(2)] for p in b]
    h = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            acc = 0.0
            for q in range(k):
                acc += ac[q][i] * bc[q][j]
            h[i, j] = acc
    u, _, vt = np.linalg.svd(h)
    v, ut = vt.T, u.T
    m = v @ ut
    det = float(m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0])  # +-1: its sign is what counts
    fix = np.array([1.0, float(np.sign(det)) + (det == 0)])
    (r00, r01), (r10, r11) = (v @ (fix[:, None] * ut)).tolist()
    # t = cb - r @ ca (einsum from zero, r's third row and column the identity's), z = 0
    t0 = cb[0] - (((0.0 + r00 * ca[0]) + r01 * ca[1]) + 0.0 * ca[2])
    t1 = cb[1] - (((0.0 + r10 * ca[0]) + r11 * ca[1]) + 0.0 * ca[2])
    # the inverse's translation, -r.T @ t (einsum from zero, t's z 0)
    x = -(((0.0 + r00 * t0) + r10 * t1) + 0.0 * 0.0)
    y = -(((0.0 + r01 * t0) + r11 * t1) + 0.0 * 0.0)
    return x, y, float(np.arctan2(np.float64(r01), np.float64(r00)))


def _seq_sum(values: list) -> float:
    """A sum from the first term on, one after the other (numpy's over a few rows)."""
    acc = values[0]
    for v in values[1:]:
        acc += v
    return acc


def transform_to_xyyaw(t) -> np.ndarray:
    """(..., 3) (dx, dy, dyaw) of planar transforms (..., 4, 4)."""
    t = np.asarray(t, dtype=float)
    return np.stack([t[..., 0, 3], t[..., 1, 3], np.arctan2(t[..., 1, 0], t[..., 0, 0])], -1)
