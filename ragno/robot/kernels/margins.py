"""The support margin of poses, compiled: `ragno.robot.stability.polygon_margin`'s bits.

One pose (`_margin_pose`), its degeneracy tolerances, a flat batch of poses, one pose
read in place (the stability guard's every tick)."""

from __future__ import annotations

import math

import numpy as np

from ragno.robot.kernels.jit import _c, _jit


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


def polygon_margins(x: np.ndarray, f: np.ndarray, c: np.ndarray) -> np.ndarray | None:
    """The kernel on x (B, 2), f (B, n, 2) and bool c (B, n) (made contiguous); None
    where a point or a contact foot is not finite."""
    # contiguous and writeable: one compiled signature (numba types read-only apart)
    out, finite = _polygon_margins(_c(x), _c(f), _c(c, np.bool_))
    return out if finite else None


def margin_one(x: np.ndarray, f: np.ndarray, c: np.ndarray) -> float | None:
    """`_margin_one` (x, f float, c bool, made contiguous); None where a point or a
    contact foot is not finite."""
    m = _margin_one(_c(x), _c(f), _c(c, np.bool_))
    return None if m != m else m
