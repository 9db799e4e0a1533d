"""The planner's obstacle avoidance: a world map of what vision saw, detours around it on the path.

Vision reports each obstacle as the near face it sees (body-frame centre, width). The
planner places that face in the world with the pose of the frame's time, gives it an
assumed depth behind the face, and keeps the convex hull of every matching sighting
(`ObstacleMap`): what left the camera's view is still known. `plan_detours` then walks the
reference path (the one from cmd/path) segment by segment; where the corridor of
half-width `half_width + margin` around a segment meets known obstacles, it inserts a
detour: an entry point on the path, two corners beside the obstacles at that clearance,
an exit point back on the path. The side needing the smaller offset wins, unless its
detour passes another obstacle or is wider than `max_offset`; if both sides are closed
the route is blocked and the robot stops.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from ragno.services.planner.follow import FollowParams, PathFollower

from ragno.msgs.stamps import TimeBase
from ragno.robot.plane import Point, convex_hull, polygon_distance, segment_polygon_distance

EPS = 1e-6
SAME_DETOUR_M = 0.5  # obstacles this near an earlier detour's centre keep its side
KEEP_SIDES = 20  # earlier detours remembered for that


@dataclass(frozen=True)
class AvoidParams:
    half_width: float = 0.16  # m, robot footprint half-width (ragno.robot.plane)
    margin: float = 0.08  # m, clearance kept beyond the half-width
    assumed_depth: float = 0.15  # m, unseen depth of an obstacle behind its face
    merge_distance: float = 0.08  # m, sightings this close are one obstacle
    min_hits: int = 3  # sightings before an obstacle is planned around
    max_offset: float = 1.0  # m, a wider detour counts as blocked
    max_range: float = 1.6  # m, farther sightings are ignored
    min_range: float = 0.40  # m, nearer ones too (legs, the floor model's strip)
    min_width: float = 0.03  # m, narrower sightings are noise (a leg, a seam)
    taper: float = 1.5  # entry/exit run per metre of offset (1: 45 degrees)

    @property
    def inflation(self) -> float:
        return self.half_width + self.margin


# ------------------------------------------------------------------------ the obstacle map
def face_polygon(
    x: float, y: float, yaw: float, bx: float, by: float, width: float, depth: float
) -> list[Point]:
    """World polygon of a face seen at body (bx, by), `width` wide across the line of sight,
    extended `depth` away from the robot, for a robot at (x, y, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    cx, cy = x + c * bx - s * by, y + s * bx + c * by
    rx, ry = cx - x, cy - y
    n = math.hypot(rx, ry) or 1.0
    ux, uy = rx / n, ry / n  # line of sight
    px, py = -uy * width / 2, ux * width / 2  # across it
    return [
        (cx + px, cy + py),
        (cx - px, cy - py),
        (cx - px + ux * depth, cy - py + uy * depth),
        (cx + px + ux * depth, cy + py + uy * depth),
    ]


@dataclass
class KnownObstacle:
    hull: list[Point]
    hits: int = 1


@dataclass
class ObstacleMap:
    """World-frame obstacles from vision sightings, merged into convex hulls."""

    p: AvoidParams = field(default_factory=AvoidParams)
    items: list[KnownObstacle] = field(default_factory=list)

    def add(self, poly: list[Point]) -> bool:
        """Merge one sighting; True if the confirmed obstacles changed."""
        near = [o for o in self.items if polygon_distance(o.hull, poly) < self.p.merge_distance]
        if not near:
            self.items.append(KnownObstacle(convex_hull(poly)))
            return self.p.min_hits <= 1
        was = [o.hits >= self.p.min_hits for o in near]
        merged = KnownObstacle(
            convex_hull([v for o in near for v in o.hull] + list(poly)),
            sum(o.hits for o in near) + 1,
        )
        grew = any(_grew(o.hull, merged.hull) for o in near)
        self.items = [o for o in self.items if all(o is not m for m in near)] + [merged]
        return merged.hits >= self.p.min_hits and (not all(was) or grew or len(near) > 1)

    def add_sightings(
        self, pose: tuple[float, float, float], sightings: list[tuple[float, float, float]]
    ) -> bool:
        """Sightings (body x, y, width) seen from pose (x, y, yaw); True if the map changed."""
        changed = False
        for bx, by, w in sightings:
            if (
                not self.p.min_range <= math.hypot(bx, by) <= self.p.max_range
                or w < self.p.min_width
            ):
                continue
            changed |= self.add(face_polygon(*pose, bx, by, w, self.p.assumed_depth))
        return changed

    def confirmed(self) -> list[list[Point]]:
        return [o.hull for o in self.items if o.hits >= self.p.min_hits]


def _grew(old: list[Point], new: list[Point], tol: float = 0.01) -> bool:
    """Whether hull `new` reaches more than `tol` beyond hull `old`."""
    return any(polygon_distance(old, [v]) > tol for v in new)


# ------------------------------------------------------------------------------ detours
@dataclass(frozen=True)
class Plan:
    waypoints: list[tuple[float, float, float]]  # world (x, y, yaw) from here to the goal
    blocked: bool = False  # no way past: stop
    detours: list[float] = field(default_factory=list)  # lateral offset of each detour, m
    centres: list[Point] = field(default_factory=list)  # world centre of each detour's obstacles
    reason: str = ""


def _frame(a: Point, b: Point):
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = math.hypot(dx, dy)
    ux, uy = (dx / length, dy / length) if length > EPS else (1.0, 0.0)

    def to_sl(p: Point) -> tuple[float, float]:
        rx, ry = p[0] - a[0], p[1] - a[1]
        return rx * ux + ry * uy, -rx * uy + ry * ux

    def to_xy(s: float, lat: float) -> Point:
        return a[0] + s * ux - lat * uy, a[1] + s * uy + lat * ux

    return length, to_sl, to_xy


def progress(path: list[Point], seg: int, s: float, x: float, y: float) -> tuple[int, float]:
    """Advance (segment, arc position) monotonically to the robot's projection on the path."""
    while seg < len(path) - 1:
        length, to_sl, _ = _frame(path[seg], path[seg + 1])
        ps, _ = to_sl((x, y))
        if ps < length - EPS or seg == len(path) - 2:
            return seg, max(s, min(ps, length))
        seg, s = seg + 1, 0.0
    return seg, s


def plan_detours(
    path: list[tuple[float, float, float]],
    seg: int,
    s_from: float,
    obstacles: list[list[Point]],
    p: AvoidParams,
    prefer: list[tuple[Point, float]] = (),
) -> Plan:
    """Waypoints from arc position (seg, s_from) of the reference `path` (its first point is
    where following started) to its end, with detours around `obstacles` (world hulls).
    `prefer` holds (world point, offset) of earlier detours: a detour around obstacles
    within SAME_DETOUR_M of such a point tries that side first (no flip-flopping)."""
    infl = p.inflation
    pts = [(w[0], w[1]) for w in path]
    out: list[tuple[float, float, float]] = []
    offsets: list[float] = []
    centres: list[Point] = []
    for i in range(seg, len(path) - 1):
        length, to_sl, to_xy = _frame(pts[i], pts[i + 1])
        yaw = path[i + 1][2]
        s0 = s_from if i == seg else 0.0
        groups = []
        for k, hull in enumerate(obstacles):
            sl = [to_sl(v) for v in hull]
            smin, smax = min(v[0] for v in sl), max(v[0] for v in sl)
            lmin, lmax = min(v[1] for v in sl), max(v[1] for v in sl)
            if lmax < -infl or lmin > infl or smax + infl <= s0 or smin - infl >= length:
                continue
            groups.append([smin - infl, smax + infl, lmin, lmax, {k}])
        groups.sort()
        merged: list[list] = []
        for g in groups:
            if merged and g[0] <= merged[-1][1]:
                m = merged[-1]
                m[1], m[2], m[3] = max(m[1], g[1]), min(m[2], g[2]), max(m[3], g[3])
                m[4] |= g[4]
            else:
                merged.append(g)
        s_last = s0
        for ga, gb, lmin, lmax, members in merged:
            hulls = [obstacles[k] for k in members]
            if i == len(path) - 2 and min(polygon_distance(h, [pts[-1]]) for h in hulls) < infl:
                return Plan(
                    out, True, offsets, centres, "the goal is within the clearance of an obstacle"
                )
            options = sorted((lmax + infl, lmin - infl), key=abs)
            centre = to_xy((ga + gb) / 2, (lmin + lmax) / 2)
            earlier = [
                o
                for q, o in prefer
                if math.hypot(q[0] - centre[0], q[1] - centre[1]) < SAME_DETOUR_M
            ]
            if earlier and (options[0] > 0) != (earlier[0] > 0):
                options.reverse()
            others = [h for k, h in enumerate(obstacles) if k not in members]
            chosen = None
            for off in options:
                if abs(off) > p.max_offset:
                    continue
                sl = []
                run = p.taper * abs(off)
                if ga - run > s_last:
                    sl.append((ga - run, 0.0))
                sl.append((max(ga, s_last), off))
                sl.append((gb, off))
                sl.append((min(gb + run, length), 0.0))
                xy = [to_xy(*v) for v in sl]
                legs = list(zip(xy, xy[1:], strict=False))
                if all(
                    segment_polygon_distance(a, b, h) >= infl - EPS for a, b in legs for h in others
                ):
                    chosen = (off, xy)
                    break
            if chosen is None:
                return Plan(out, True, offsets, centres, "blocked on both sides")
            offsets.append(chosen[0])
            centres.append(centre)
            out += [(x, y, yaw) for x, y in chosen[1]]
            s_last = min(gb + p.taper * abs(chosen[0]), length)
        out.append(path[i + 1])
    return Plan(out, False, offsets, centres)


class PoseHistory:
    """Recent stamped poses, to place a camera frame's sightings with the pose of its time."""

    def __init__(self, keep_s: float = 3.0):
        self.keep_s = keep_s
        self._poses: deque[tuple[float, float, float, float]] = deque()
        self.timebase = TimeBase()

    def add(self, t: float, x: float, y: float, yaw: float) -> None:
        if self.timebase.restarted(t):
            # the robot's clock restarted: the old poses would never age out (the deque
            # would grow and every lookup slow down) and would answer for the new times
            self._poses.clear()
        self._poses.append((t, x, y, yaw))
        while self._poses and self._poses[0][0] < t - self.keep_s:
            self._poses.popleft()

    def at(self, t: float, tolerance: float = 0.25) -> tuple[float, float, float] | None:
        """The pose nearest in time to t, None if none is within `tolerance` s."""
        if not self._poses:
            return None
        best = min(self._poses, key=lambda q: abs(q[0] - t))
        return best[1:] if abs(best[0] - t) <= tolerance else None


class Navigator:
    """The planner's logic without I/O: a reference path, the obstacle map, the planned
    route with its detours, and pure pursuit along it."""

    def __init__(self, follow: FollowParams, avoid: AvoidParams):
        self.avoid = avoid
        self.follower = PathFollower(follow)
        self.map = ObstacleMap(avoid)
        self.reference: list[tuple[float, float, float]] = []
        self._pending: list[tuple[float, float, float]] | None = None
        self.seg, self.s = 0, 0.0
        self.plan = Plan([])
        self.replan = False
        self.plan_changed = False  # a new route to publish (planner/path)
        self.max_offset = 0.0  # largest detour offset planned, m
        self._sides: list[tuple[Point, float]] = []  # earlier detours (see plan_detours)

    @property
    def active(self) -> bool:
        return self._pending is not None or not self.follower.done or self.plan.blocked

    @property
    def blocked(self) -> bool:
        return self.plan.blocked

    def set_path(self, waypoints: list[tuple[float, float, float]]) -> None:
        """A new reference path; it starts from the robot's pose at the next command."""
        self._pending = list(waypoints) if waypoints else None
        self.plan = Plan([])
        if not waypoints:
            self.follower.set_path([])

    def observe(
        self, pose: tuple[float, float, float], sightings: list[tuple[float, float, float]]
    ) -> None:
        """Vision's obstacles (body x, y, width) seen from `pose` (world x, y, yaw)."""
        if self.map.add_sightings(pose, sightings):
            self.replan = True

    def _replan(self) -> None:
        self._sides += list(zip(self.plan.centres, self.plan.detours, strict=True))
        self._sides = self._sides[-KEEP_SIDES:]
        plan = plan_detours(
            self.reference,
            self.seg,
            self.s,
            self.map.confirmed(),
            self.avoid,
            prefer=self._sides[::-1],
        )
        self.replan = False
        if plan.waypoints != self.plan.waypoints or plan.blocked != self.plan.blocked:
            self.plan_changed = True
            if plan.detours:
                self.max_offset = max(self.max_offset, max(abs(o) for o in plan.detours))
            if not plan.blocked:
                self.follower.set_path(plan.waypoints)
        self.plan = plan

    def command(
        self, x: float, y: float, yaw: float, near: list[tuple[float, float]] = ()
    ) -> tuple[float, float, float]:
        """(vx, vy, wz) body frame; `near` are vision's (distance, bearing) for slowing."""
        if self._pending is not None:
            self.reference = [(x, y, yaw), *self._pending]
            self._pending = None
            self.seg, self.s = 0, 0.0
            self.replan = True
        if not self.reference:
            return 0.0, 0.0, 0.0
        self.seg, self.s = progress([(w[0], w[1]) for w in self.reference], self.seg, self.s, x, y)
        if self.replan:
            self._replan()
        if self.plan.blocked:
            return 0.0, 0.0, 0.0
        return self.follower.command(x, y, yaw, near)
