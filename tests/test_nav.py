"""The map and the route search (ragno/nav) and the planner's navigator, without I/O.

A ray-cast camera stands in for vision: per column, the free ground up to the first box
side it meets (or the range), with the box's height, as vision/obstacles carries it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from ragno.services.planner.follow import FollowParams
from ragno.services.planner.navigate import Navigator, NavParams

from ragno.nav.grid import GridParams, OccupancyGrid
from ragno.nav.route import plan_route
from ragno.nav.search import SearchParams, astar, clearance
from ragno.robot.plane import polygon_distance, robot_footprint, robot_half_width, transform

HALF = robot_half_width()
SEARCH = SearchParams(inflation=HALF + 0.08, footprint=HALF)
CAMERA_X, RANGE, NEAR = 0.125, 1.5, 0.12
HFOV = math.radians(58)


def box(x, y, sx, sy, yaw_deg=0.0):
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    pts = [(-sx / 2, -sy / 2), (sx / 2, -sy / 2), (sx / 2, sy / 2), (-sx / 2, sy / 2)]
    return [(x + c * u - s * v, y + s * u + c * v) for u, v in pts]


def _ray_hit(o, d, poly) -> float:
    """Distance along the ray o + t d to the polygon's boundary (inf: missed)."""
    best = math.inf
    for a, b in zip(poly, poly[1:] + poly[:1], strict=True):
        ex, ey = b[0] - a[0], b[1] - a[1]
        den = d[0] * ey - d[1] * ex
        if abs(den) < 1e-12:
            continue
        t = ((a[0] - o[0]) * ey - (a[1] - o[1]) * ex) / den
        u = ((a[0] - o[0]) * d[1] - (a[1] - o[1]) * d[0]) / den
        if t > 0 and 0 <= u <= 1:
            best = min(best, t)
    return best


def camera_edges(pose, boxes, cols=64):
    """Body-frame edges (x, y, hit, height) of what a camera at `pose` sees of `boxes`
    (polygon, height)."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    o = (x + c * CAMERA_X, y + s * CAMERA_X)
    ex, ey, hit, tall = [], [], [], []
    for b in np.linspace(HFOV / 2, -HFOV / 2, cols):
        d = (math.cos(yaw + b), math.sin(yaw + b))
        t, h = RANGE, 0.0
        for poly, height in boxes:
            th = _ray_hit(o, d, poly)
            if th < t:
                t, h = th, height
        ex.append(CAMERA_X + t * math.cos(b))
        ey.append(t * math.sin(b))
        hit.append(t < RANGE)
        tall.append(h)
    return ex, ey, hit, tall


def _blocked_grid(boxes, points=((0, 0), (4, 0))):
    """A map whose cells inside the (convex, counter-clockwise) boxes are occupied."""
    g = OccupancyGrid.around(list(points))
    res = g.p.resolution
    xs, ys = np.meshgrid(
        g.origin[0] + (np.arange(g.width) + 0.5) * res,
        g.origin[1] + (np.arange(g.height) + 0.5) * res,
    )
    for poly, height in boxes:
        inside = np.ones(xs.shape, bool)
        for (ax, ay), (bx, by) in zip(poly, poly[1:] + poly[:1], strict=True):
            inside &= (bx - ax) * (ys - ay) - (by - ay) * (xs - ax) >= 0
        g.logodds[inside] = 3.0
        g.tallest[inside] = height
    return g


# ------------------------------------------------------------------------------ the map
def test_a_seen_box_becomes_occupied_and_the_ground_before_it_free():
    g = OccupancyGrid.around([(0, 0), (3, 0)])
    boxes = [(box(1.0, 0.0, 0.1, 0.3), 0.15)]
    edges = camera_edges((0, 0, 0), boxes)
    assert g.integrate((0, 0, 0), CAMERA_X, edges, NEAR, RANGE) is False  # one view: not yet
    assert g.integrate((0, 0, 0), CAMERA_X, edges, NEAR, RANGE) is True
    r, c, _ = g.cells(np.array([0.96, 0.6, 1.3]), np.array([0.0, 0.0, 0.5]))
    assert g.occupied()[r[0], c[0]]  # the face
    assert g.logodds[r[1], c[1]] < 0  # free ground in front of it
    assert g.logodds[r[2], c[2]] < 0  # beside it
    behind = g.cells(np.array([1.4]), np.array([0.0]))
    assert g.logodds[behind[0][0], behind[1][0]] == 0  # hidden: unknown
    assert g.blocking(0.03)[r[0], c[0]] and not g.blocking(0.2)[r[0], c[0]]


def test_a_false_obstacle_is_cleared_by_later_views_of_free_ground():
    g = OccupancyGrid.around([(0, 0), (3, 0)])
    ghost = camera_edges((0, 0, 0), [(box(1.0, 0.0, 0.1, 0.3), 0.05)])
    for _ in range(3):
        g.integrate((0, 0, 0), CAMERA_X, ghost, NEAR, RANGE)
    assert g.occupied().any()
    clear = camera_edges((0, 0, 0), [])
    for _ in range(10):
        g.integrate((0.2, 0.1, 0.1), CAMERA_X, clear, NEAR, RANGE)
    assert not g.occupied().any()


def test_the_message_bytes_say_unknown_free_and_occupied():
    g = OccupancyGrid((0.0, 0.0), 4, 2, GridParams())
    g.logodds[0, 0], g.logodds[0, 1] = 3.0, -2.0
    occ = np.frombuffer(g.occupancy_bytes(), np.uint8)
    assert occ[0] > 200 and occ[1] < 40 and occ[2] == 255 and len(occ) == 8


def test_a_map_larger_than_its_bound_is_an_error_that_says_why():
    with pytest.raises(ValueError, match="exceeds"):
        OccupancyGrid.around([(0, 0), (100, 100)])


# ---------------------------------------------------------------------------- the search
def test_astar_finds_the_shortest_open_path_around_a_box():
    g = _blocked_grid([(box(2.0, 0.0, 0.1, 0.6), 0.15)])
    route = plan_route(g, 0.03, (0.0, 0.0), [(4.0, 0.0, 0.0)], SEARCH)
    assert not route.blocked and route.waypoints[-1][:2] == (4.0, 0.0)
    pts = [(0.0, 0.0)] + [w[:2] for w in route.waypoints]
    poly = box(2.0, 0.0, 0.1, 0.6)
    for a, b in zip(pts, pts[1:], strict=False):
        for k in np.linspace(0, 1, 50):
            p = (a[0] + k * (b[0] - a[0]), a[1] + k * (b[1] - a[1]))
            assert polygon_distance(poly, [p]) > SEARCH.inflation - 0.04  # a cell's rounding
    # Not much longer than the shortest way around at that clearance.
    shortest = 2 * math.hypot(2.0, 0.3 + SEARCH.inflation)
    total = sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False))
    assert total < shortest * 1.08


def test_a_wall_without_a_gap_is_blocked_and_a_gap_wide_enough_is_not():
    wall = [(box(2.0, 1.6, 0.1, 3.0), 0.2), (box(2.0, -1.6, 0.1, 3.0), 0.2)]  # gap 0.2 m
    g = _blocked_grid(wall)
    route = plan_route(g, 0.03, (0.0, 0.0), [(4.0, 0.0, 0.0)], SEARCH)
    assert route.blocked and "no open way" in route.reason
    wide = [(box(2.0, 1.9, 0.1, 3.0), 0.2), (box(2.0, -1.9, 0.1, 3.0), 0.2)]  # gap 0.8 m
    route = plan_route(_blocked_grid(wide), 0.03, (0.0, 0.0), [(4.0, 0.0, 0.0)], SEARCH)
    assert not route.blocked


def test_a_climbable_box_is_walked_over():
    low = [(box(2.0, 0.0, 0.1, 6.0), 0.02)]  # across the whole map
    g = _blocked_grid(low)
    route = plan_route(g, 0.03, (0.0, 0.0), [(4.0, 0.0, 0.0)], SEARCH)
    assert not route.blocked and len(route.waypoints) == 1  # straight over it
    assert plan_route(g, 0.01, (0.0, 0.0), [(4.0, 0.0, 0.0)], SEARCH).blocked


def test_a_goal_inside_an_obstacles_clearance_is_blocked_with_the_reason():
    g = _blocked_grid([(box(4.0, 0.0, 0.2, 0.2), 0.2)])
    route = plan_route(g, 0.03, (0.0, 0.0), [(4.0, 0.0, 0.0)], SEARCH)
    assert route.blocked and "goal" in route.reason


def test_waypoints_are_visited_in_order():
    g = _blocked_grid([], points=((0, 0), (2, 2)))
    refs = [(2.0, 0.0, 0.0), (2.0, 2.0, 0.0), (0.0, 2.0, 0.0)]
    route = plan_route(g, 0.03, (0.0, 0.0), refs, SEARCH)
    assert [route.waypoints[i][:2] for i in route.marks] == [r[:2] for r in refs]


def test_clearance_is_the_distance_to_the_nearest_blocking_cell():
    b = np.zeros((20, 20), bool)
    b[10, 10] = True
    d = clearance(b, 0.05)
    assert d[10, 10] == 0 and abs(d[10, 16] - (6 * 0.05 - 0.025)) < 0.01
    assert np.isinf(clearance(np.zeros((3, 3), bool), 0.05)).all()
    ok = d > 0.2
    assert astar(ok, d, (10, 2), (10, 18), SEARCH, 0.05) is not None


# ------------------------------------------------------------------------- the navigator
def _walk(nav, boxes, pose=(0.0, 0.0, 0.0), dt=0.1, steps=1500):
    """A kinematic robot following the navigator, seeing `boxes` every step; the poses."""
    x, y, yaw = pose
    poses = []
    for k in range(steps):
        nav.observe((x, y, yaw), camera_edges((x, y, yaw), boxes), NEAR)
        vx, vy, wz = nav.command(x, y, yaw, k * dt)
        poses.append((x, y, yaw))
        if not nav.active:
            break
        c, s = math.cos(yaw), math.sin(yaw)
        x, y, yaw = x + (c * vx - s * vy) * dt, y + (s * vx + c * vy) * dt, yaw + wz * dt
    return poses


def _least_clearance(poses, boxes) -> float:
    return min(
        polygon_distance(transform(robot_footprint(), *p), poly)
        for p in poses
        for poly, h in boxes
        if h > 0.03
    )


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0])
def test_the_navigator_walks_a_two_waypoint_path_between_two_boxes(yaw_deg):
    boxes = [(box(1.0, 0.05, 0.1, 0.4, yaw_deg), 0.15), (box(2.2, 0.7, 0.3, 0.2), 0.1)]
    nav = Navigator(FollowParams(), NavParams())
    nav.set_path([(2.0, 0.0, 0.0), (2.5, 1.4, 0.0)])
    poses = _walk(nav, boxes)
    assert not nav.active and math.dist(poses[-1][:2], (2.5, 1.4)) < 0.05
    assert _least_clearance(poses, boxes) > 0.03
    assert nav.searches >= 2  # it replanned as it saw the boxes


def test_the_navigator_stops_blocked_only_while_no_way_exists():
    wall = [(box(1.2, 0.0, 0.1, 6.0), 0.2)]
    nav = Navigator(FollowParams(), NavParams())
    nav.set_path([(2.5, 0.0, 0.0)])
    poses = _walk(nav, wall, steps=3000)
    assert nav.blocked and nav.active and poses[-1][0] < 1.2 - HALF
    assert "no open way" in nav.route.reason
