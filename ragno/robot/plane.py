"""Plane geometry for planning and metrics: convex hulls, polygon distances, the robot footprint."""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

Point = tuple[float, float]


def convex_hull(points: Sequence[Point]) -> list[Point]:
    """Counter-clockwise convex hull (Andrew's monotone chain); fewer than 3 points as given."""
    pts = sorted(set((float(x), float(y)) for x, y in points))
    if len(pts) < 3:
        return pts

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[Point] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[Point] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _point_segment(p: Point, a: Point, b: Point) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    n = dx * dx + dy * dy
    t = 0.0 if n == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / n))
    return math.hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy)


def _segments_cross(a: Point, b: Point, c: Point, d: Point) -> bool:
    def orient(p, q, r):
        v = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
        return int(v > 0) - int(v < 0)

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    return o1 != o2 and o3 != o4 and 0 not in (o1, o2, o3, o4)


def point_in_polygon(p: Point, poly: Sequence[Point]) -> bool:
    """Inside a convex counter-clockwise polygon (the border counts as inside)."""
    if len(poly) < 3:
        return False
    for a, b in zip(poly, [*poly[1:], poly[0]], strict=True):
        if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) < 0:
            return False
    return True


def _edges(poly: Sequence[Point]):
    if len(poly) == 1:
        return [(poly[0], poly[0])]
    return list(zip(poly, [*poly[1:], poly[0]], strict=True))


def segment_polygon_distance(a: Point, b: Point, poly: Sequence[Point]) -> float:
    """Distance from segment ab to a convex polygon, 0 if they touch or overlap."""
    if point_in_polygon(a, poly) or point_in_polygon(b, poly):
        return 0.0
    best = math.inf
    for c, d in _edges(poly):
        if _segments_cross(a, b, c, d):
            return 0.0
        best = min(
            best,
            _point_segment(a, c, d),
            _point_segment(b, c, d),
            _point_segment(c, a, b),
            _point_segment(d, a, b),
        )
    return best


def polygon_distance(p: Sequence[Point], q: Sequence[Point]) -> float:
    """Distance between two convex polygons, 0 if they overlap."""
    if any(point_in_polygon(v, q) for v in p) or any(point_in_polygon(v, p) for v in q):
        return 0.0
    return min(segment_polygon_distance(a, b, q) for a, b in _edges(p))


def transform(poly: Sequence[Point], x: float, y: float, yaw: float) -> list[Point]:
    """Body-frame points placed at pose (x, y, yaw)."""
    x, y, c, s = float(x), float(y), math.cos(yaw), math.sin(yaw)
    return [(x + c * u - s * v, y + s * u + c * v) for u, v in poly]


@lru_cache(maxsize=1)
def robot_footprint() -> tuple[Point, ...]:
    """Body-frame rectangle around the body box and the standing feet (foot radius included),
    counter-clockwise: what must not touch an obstacle."""
    from ragno.robot import kinematics
    from ragno.robot.geometry import ROBOT

    feet = kinematics.feet_body(kinematics.standing_joints())
    r = ROBOT.foot_radius
    hx, hy = ROBOT.body_size[0] / 2, ROBOT.body_size[1] / 2
    x0, x1 = min(-hx, float(feet[:, 0].min()) - r), max(hx, float(feet[:, 0].max()) + r)
    y0, y1 = min(-hy, float(feet[:, 1].min()) - r), max(hy, float(feet[:, 1].max()) + r)
    return ((x1, y1), (x0, y1), (x0, y0), (x1, y0))


def robot_half_width() -> float:
    fp = robot_footprint()
    return max(abs(v) for _, v in fp)


def robot_reach_radius() -> float:
    """The footprint's farthest point from the body origin (a corner): the disc a robot
    turned any way stays inside."""
    return max(math.hypot(x, y) for x, y in robot_footprint())
