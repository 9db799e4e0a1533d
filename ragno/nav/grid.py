"""The map: a world-frame log-odds occupancy grid built from vision's free space and obstacles.

Each camera frame gives, per image column, the free ground from the nearest row in view
to an edge point: the vision's range (free all the way) or something standing there, with
an upper bound of its height. Placed with the robot's pose of the frame's time, every
cell a column's ray crosses before its edge is evidence of free ground, the edge cell and
`assumed_depth` behind it evidence of an obstacle. Evidence adds in log-odds (each
observation at most once a frame), clamped so that a cell can change its mind: a floor
patch once taken for an obstacle is cleared by later views of free ground, a real box
keeps being hit. Cells never seen stay unknown (log-odds 0). The height bound kept per
cell is the largest seen (the conservative one): a cell is climbable when even that is
below the planner's climbing height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

UNKNOWN = 255  # the message's byte for a cell never seen


@dataclass(frozen=True)
class GridParams:
    resolution: float = 0.05  # m a cell
    margin: float = 2.5  # m of map around the path's bounding box
    l_hit: float = 0.85  # log-odds an obstacle observation adds
    l_free: float = -0.4  # ... and a free one
    l_min: float = -2.0  # clamps: a cell can always be turned by a few observations
    l_max: float = 3.5
    l_occupied: float = 1.2  # above: occupied (two hits; p = 0.77)
    assumed_depth: float = 0.10  # m behind a seen face also taken as occupied
    # Edges nearer than this to the camera are the robot's own front legs as often as
    # an obstacle: such a column says nothing (what stands that near was seen before).
    min_edge: float = 0.25
    # A ground row spans more metres the farther it looks, and near the horizon the floor's
    # texture blurs into tones unlike the floor: a hit counts fully up to `sure_range` m
    # from the camera, then less, down to `far_weight` of it at the vision's range.
    sure_range: float = 1.0
    far_weight: float = 0.2
    max_cells: int = 600 * 600


class OccupancyGrid:
    """Log-odds cells, row-major (row = y), over a fixed world rectangle."""

    def __init__(self, origin: tuple[float, float], width: int, height: int, p: GridParams):
        if width * height > p.max_cells:
            raise ValueError(
                f"a map of {width} x {height} cells exceeds {p.max_cells}: the path spans "
                f"more than {math.sqrt(p.max_cells) * p.resolution:.0f} m"
            )
        self.p = p
        self.origin = (float(origin[0]), float(origin[1]))
        self.width, self.height = int(width), int(height)
        self.logodds = np.zeros((self.height, self.width), np.float32)
        self.tallest = np.full((self.height, self.width), -1.0, np.float32)  # -1: never hit
        self.version = 0  # counts changes of the occupied set

    @classmethod
    def around(cls, points: list[tuple[float, float]], p: GridParams = GridParams()):
        """A grid covering `points` (start, waypoints) and `p.margin` around them."""
        xs, ys = [q[0] for q in points], [q[1] for q in points]
        x0, y0 = min(xs) - p.margin, min(ys) - p.margin
        w = int(math.ceil((max(xs) + p.margin - x0) / p.resolution))
        h = int(math.ceil((max(ys) + p.margin - y0) / p.resolution))
        return cls((x0, y0), w, h, p)

    # ------------------------------------------------------------------ cells
    def cells(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows, cols, inside) of world points."""
        c = np.floor((np.asarray(x) - self.origin[0]) / self.p.resolution).astype(int)
        r = np.floor((np.asarray(y) - self.origin[1]) / self.p.resolution).astype(int)
        inside = (c >= 0) & (c < self.width) & (r >= 0) & (r < self.height)
        return r, c, inside

    def centre(self, r: int, c: int) -> tuple[float, float]:
        res = self.p.resolution
        return self.origin[0] + (c + 0.5) * res, self.origin[1] + (r + 0.5) * res

    def occupied(self) -> np.ndarray:
        return self.logodds > self.p.l_occupied

    def blocking(self, climb_max: float) -> np.ndarray:
        """Occupied cells too tall to walk over."""
        return self.occupied() & (self.tallest > climb_max)

    # ----------------------------------------------------------------- update
    def integrate(
        self,
        pose: tuple[float, float, float],
        camera_x: float,
        edges: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        near_range: float,
        max_range: float = math.inf,
    ) -> bool:
        """One frame seen from `pose` (world x, y, yaw): `edges` are per column the body
        (x, y) of the free space's edge, whether something stands there, its height
        bound; the camera sits `camera_x` ahead of the body origin and sees the ground
        from `near_range` ahead of it. True if the occupied set changed."""
        ex, ey, hit, tall = (np.asarray(a, float) for a in edges)
        if not len(ex):
            return False
        x, y, yaw = pose
        res = self.p.resolution
        dx, dy = ex - camera_x, ey
        length = np.hypot(dx, dy)
        keep = (length > max(near_range, self.p.min_edge)) & (length <= max_range + res)
        if not keep.any():
            return False
        dx, dy, length, hit, tall = dx[keep], dy[keep], length[keep], hit[keep] > 0, tall[keep]
        # Samples along each ray (half a cell apart) from the near edge of the view to the
        # edge point, then beyond it by the assumed depth for those that hit.
        step = res / 2
        n = int(math.ceil((max_range + self.p.assumed_depth) / step)) + 1
        s = np.arange(n) * step  # m along the ray from the camera
        ux, uy = dx / length, dy / length
        bx = camera_x + s[None, :] * ux[:, None]
        by = s[None, :] * uy[:, None]
        end = length[:, None]
        free = (s[None, :] >= near_range) & (s[None, :] < end - res)
        occ = hit[:, None] & (s[None, :] >= end) & (s[None, :] <= end + self.p.assumed_depth)
        c, sn = math.cos(yaw), math.sin(yaw)
        wx, wy = x + c * bx - sn * by, y + sn * bx + c * by
        r, col, inside = self.cells(wx, wy)
        flat = r * self.width + col
        free_cells = np.unique(flat[free & inside])
        occ_mask = occ & inside
        weight = np.broadcast_to(self._hit_weight(length, max_range)[:, None], occ.shape)
        cells, w = flat[occ_mask], weight[occ_mask]
        tall_of = np.broadcast_to(tall[:, None], occ.shape)[occ_mask]
        order = np.lexsort((-w, cells))  # per cell, its strongest hit first
        occ_cells, first = np.unique(cells[order], return_index=True)
        free_cells = np.setdiff1d(free_cells, occ_cells, assume_unique=True)
        return self._apply(free_cells, occ_cells, tall_of[order][first], w[order][first])

    def _hit_weight(self, length: np.ndarray, max_range: float) -> np.ndarray:
        """How much a hit at `length` m from the camera counts (GridParams.sure_range)."""
        p = self.p
        span = max(max_range - p.sure_range, 1e-6) if math.isfinite(max_range) else math.inf
        frac = np.clip((length - p.sure_range) / span, 0.0, 1.0)
        return 1.0 - (1.0 - p.far_weight) * frac

    def clear_footprint(self, polygon: list[tuple[float, float]]) -> bool:
        """Cells under the robot are free (it stands there): evidence against whatever was
        taken for an obstacle where the robot now is."""
        xs, ys = [q[0] for q in polygon], [q[1] for q in polygon]
        r0, c0, _ = self.cells(np.array([min(xs)]), np.array([min(ys)]))
        r1, c1, _ = self.cells(np.array([max(xs)]), np.array([max(ys)]))
        rr = np.arange(max(0, r0[0]), min(self.height, r1[0] + 1))
        cc = np.arange(max(0, c0[0]), min(self.width, c1[0] + 1))
        if not len(rr) or not len(cc):
            return False
        cells = (rr[:, None] * self.width + cc[None, :]).ravel()
        return self._apply(cells, np.empty(0, int), np.empty(0), np.empty(0))

    def _apply(self, free_cells, occ_cells, occ_tall, occ_weight) -> bool:
        lo = self.logodds.reshape(-1)
        before = lo[np.concatenate([free_cells, occ_cells])] > self.p.l_occupied
        lo[free_cells] = np.maximum(lo[free_cells] + self.p.l_free, self.p.l_min)
        lo[occ_cells] = np.minimum(lo[occ_cells] + self.p.l_hit * occ_weight, self.p.l_max)
        tallest = self.tallest.reshape(-1)
        tallest[occ_cells] = np.maximum(tallest[occ_cells], occ_tall)
        after = lo[np.concatenate([free_cells, occ_cells])] > self.p.l_occupied
        changed = bool((before != after).any())
        if changed:
            self.version += 1
        return changed

    # ---------------------------------------------------------------- export
    def occupancy_bytes(self) -> bytes:
        """Row-major bytes: 0..254 the probability of occupied x 254, 255 never seen."""
        prob = 1.0 / (1.0 + np.exp(-self.logodds))
        out = np.round(prob * 254).astype(np.uint8)
        out[self.logodds == 0] = UNKNOWN
        return out.tobytes()

    def climbable_bytes(self, climb_max: float) -> bytes:
        return (self.occupied() & ~self.blocking(climb_max)).astype(np.uint8).tobytes()
