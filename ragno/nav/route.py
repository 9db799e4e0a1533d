"""A route through the map: the reference waypoints in order, each leg searched with A*.

`plan_route` searches from the robot to the next reference waypoint, from there to the
one after, ... to the goal, on one inflated grid (ragno/nav/search.py), and returns the
pulled-straight world waypoints with the index where each reference waypoint is reached.
A leg that has no open path makes the route blocked, with the reason; so does a
waypoint inside an obstacle's clearance. `route_open` tells whether a planned route is
still open on a changed map (then it need not be searched again).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ragno.nav.grid import OccupancyGrid
from ragno.nav.search import SearchParams, astar, clearance, line_open, open_cells, pull_straight

Pose2 = tuple[float, float, float]


@dataclass(frozen=True)
class Route:
    waypoints: list[Pose2] = field(default_factory=list)  # world (x, y, yaw) to the goal
    marks: list[int] = field(default_factory=list)  # index of each reference waypoint
    blocked: bool = False
    reason: str = ""
    cells: int = 0  # grid cells the legs pass (for the log)


@dataclass
class Inflated:
    """The open cells of one map version, for one start."""

    grid: OccupancyGrid
    dist: np.ndarray
    ok: np.ndarray
    start: tuple[int, int]

    @classmethod
    def of(cls, grid: OccupancyGrid, climb_max: float, start_xy, p: SearchParams):
        dist = clearance(grid.blocking(climb_max), grid.p.resolution)
        start = cell_of(grid, *start_xy)
        ok = open_cells(dist, start, p, grid.p.resolution)
        ok[start] = True
        return cls(grid, dist, ok, start)


def cell_of(grid: OccupancyGrid, x: float, y: float) -> tuple[int, int]:
    """The cell of a world point, clamped into the grid."""
    r, c, _ = grid.cells(np.array([x]), np.array([y]))
    return int(np.clip(r[0], 0, grid.height - 1)), int(np.clip(c[0], 0, grid.width - 1))


def plan_route(
    grid: OccupancyGrid,
    climb_max: float,
    start_xy: tuple[float, float],
    refs: list[Pose2],
    p: SearchParams,
) -> Route:
    """The route from `start_xy` through the reference waypoints `refs` (module doc)."""
    inf = Inflated.of(grid, climb_max, start_xy, p)
    res = grid.p.resolution
    out: list[Pose2] = []
    marks: list[int] = []
    here = inf.start
    cells = 0
    for k, (x, y, yaw) in enumerate(refs):
        goal = cell_of(grid, x, y)
        name = "the goal" if k == len(refs) - 1 else f"waypoint {k + 1}"
        if inf.dist[goal] <= p.inflation and not inf.ok[goal]:
            return Route(out, marks, True, f"{name} is within the clearance of an obstacle", cells)
        path = astar(inf.ok, inf.dist, here, goal, p, res)
        if path is None:
            return Route(out, marks, True, f"no open way to {name} on the map", cells)
        cells += len(path)
        corners = pull_straight(inf.ok, path)
        heading = yaw
        for r, c in corners[1:-1]:
            cx, cy = grid.centre(r, c)
            out.append((cx, cy, heading))
        out.append((x, y, yaw))  # the waypoint itself, not its cell's centre
        marks.append(len(out) - 1)
        here = goal
    return Route(out, marks, False, "", cells)


def route_open(inf: Inflated, start_xy: tuple[float, float], route: Route) -> bool:
    """Whether every leg of `route`, from `start_xy`, still runs through open cells."""
    pts = [start_xy] + [(w[0], w[1]) for w in route.waypoints]
    cells = [cell_of(inf.grid, x, y) for x, y in pts]
    return all(line_open(inf.ok, a, b) for a, b in zip(cells, cells[1:], strict=False))


def length(start_xy: tuple[float, float], route: Route) -> float:
    pts = [start_xy] + [(w[0], w[1]) for w in route.waypoints]
    return sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False))
