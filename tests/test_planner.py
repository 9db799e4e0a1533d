"""The planner's path follower reaches goals; the service follows a path over real Zenoh."""

from __future__ import annotations

import math

import pytest
from conftest import wait_until
from ragno.services.planner.follow import FollowParams, PathFollower

from ragno.cli.params import alive
from ragno.msgs import BodyPose, Path, Waypoint, keys
from ragno.runtime import codec


def _drive(follower, x=0.0, y=0.0, yaw=0.0, dt=0.1, steps=600, obstacles=()):
    for _ in range(steps):
        vx, vy, wz = follower.command(x, y, yaw, obstacles)
        if follower.done:
            break
        c, s = math.cos(yaw), math.sin(yaw)
        x += (c * vx - s * vy) * dt
        y += (s * vx + c * vy) * dt
        yaw += wz * dt
    return x, y, yaw


def test_follower_reaches_the_goal_of_a_polyline():
    f = PathFollower(FollowParams())
    f.set_path([(0.3, 0.0, 0.0), (0.3, 0.3, 0.0), (0.0, 0.3, 0.0)])
    x, y, _ = _drive(f)
    assert f.done and math.hypot(x - 0.0, y - 0.3) < 0.035


def test_follower_holding_heading_walks_sideways():
    f = PathFollower(FollowParams(face_path=False))
    f.set_path([(0.0, 0.4, 0.0)])
    vx, vy, wz = f.command(0.0, 0.0, 0.0)
    assert vy > 0.1 and abs(vx) < 1e-9 and abs(wz) < 1e-9


def test_obstacle_ahead_stops_forward_motion_only():
    f = PathFollower(FollowParams(face_path=False))
    f.set_path([(1.0, 0.2, 0.0)])
    vx, vy, _ = f.command(0.0, 0.0, 0.0, obstacles=[(0.05, 0.0)])
    assert vx == 0.0 and vy > 0.0
    vx2, _, _ = f.command(0.0, 0.0, 0.0, obstacles=[(0.3, 0.0)])
    vx3, _, _ = f.command(0.0, 0.0, 0.0)
    assert 0.0 < vx2 < vx3


def test_planner_service_follows_a_path(start_service, zsession, robot_name):
    svc = start_service("planner", "--rate-hz", "20")
    assert wait_until(lambda: "planner" in alive(zsession, robot_name, 0.5), 10), svc.output()
    cmds = []
    sub = zsession.declare_subscriber(
        keys.CMD_VELOCITY.expr(robot_name),
        lambda s: cmds.append(codec.decode(keys.CMD_VELOCITY, s.payload.to_bytes())),
    )
    pose = BodyPose(x=0.0, y=0.0, yaw=0.0, source="odometry")
    pose.header.seq = 1
    zsession.put(keys.STATE_ODOM.expr(robot_name), pose.SerializeToString())
    path = Path(waypoints=[Waypoint(x=1.0, y=0.0)])
    path.header.seq = 1
    zsession.put(keys.CMD_PATH.expr(robot_name), path.SerializeToString())
    for _ in range(20):
        zsession.put(keys.STATE_ODOM.expr(robot_name), pose.SerializeToString())
        if wait_until(lambda: len(cmds) >= 3, 0.1):
            break
    assert len(cmds) >= 3, svc.output()
    assert cmds[-1].vx > 0.05 and abs(cmds[-1].vy) < 1e-6
    # At the goal: one zero command, then silence.
    pose.x = 1.0
    for _ in range(10):
        zsession.put(keys.STATE_ODOM.expr(robot_name), pose.SerializeToString())
        if wait_until(lambda: cmds[-1].vx == 0.0, 0.1):
            break
    assert cmds[-1].vx == 0.0 and cmds[-1].vy == 0.0, svc.output()
    n = len(cmds)
    assert not wait_until(lambda: len(cmds) > n, 0.4)
    assert "goal reached" in svc.output()
    sub.undeclare()
    assert svc.terminate()[0] == 0


# ------------------------------------------------------------------ obstacle avoidance
from ragno.services.planner.avoid import (  # noqa: E402
    AvoidParams,
    Navigator,
    ObstacleMap,
    PoseHistory,
    face_polygon,
    plan_detours,
)

BOX = [(0.95, -0.15), (1.05, -0.15), (1.05, 0.15), (0.95, 0.15)]  # across the x axis


def test_a_box_on_the_path_gets_a_detour_that_rejoins_it():
    p = AvoidParams(half_width=0.16, margin=0.08)
    plan = plan_detours([(0, 0, 0), (2, 0, 0)], 0, 0.0, [BOX], p)
    assert not plan.blocked and len(plan.detours) == 1
    off = plan.detours[0]
    assert abs(off) == pytest.approx(0.15 + 0.24)
    ys = [w[1] for w in plan.waypoints]
    assert ys[0] == 0.0 and ys[-1] == 0.0 and max(map(abs, ys)) == pytest.approx(abs(off))
    # The detour's legs keep the inflation from the box.
    from ragno.robot.plane import segment_polygon_distance

    pts = [(0.0, 0.0)] + [(w[0], w[1]) for w in plan.waypoints]
    assert (
        min(segment_polygon_distance(a, b, BOX) for a, b in zip(pts, pts[1:], strict=False))
        >= 0.24 - 1e-9
    )
    # Off the corridor: no detour.
    beside = [(x, y + 0.6) for x, y in BOX]
    assert plan_detours([(0, 0, 0), (2, 0, 0)], 0, 0.0, [beside], p).detours == []


def test_the_free_side_is_taken_and_both_closed_stops():
    p = AvoidParams(half_width=0.16, margin=0.08)
    off_centre = [(x, y + 0.05) for x, y in BOX]  # more of it left: go right
    assert plan_detours([(0, 0, 0), (2, 0, 0)], 0, 0.0, [off_centre], p).detours[0] < 0
    wall_r = [(0.7, -0.5), (1.3, -0.5), (1.3, -0.45), (0.7, -0.45)]
    plan = plan_detours([(0, 0, 0), (2, 0, 0)], 0, 0.0, [off_centre, wall_r], p)
    assert plan.detours[0] > 0 and not plan.blocked  # right closed: left
    wall_l = [(x, -y) for x, y in wall_r]
    plan = plan_detours([(0, 0, 0), (2, 0, 0)], 0, 0.0, [off_centre, wall_r, wall_l], p)
    assert plan.blocked and "both sides" in plan.reason
    wide = [(0.95, -2.0), (1.05, -2.0), (1.05, 2.0), (0.95, 2.0)]
    assert plan_detours([(0, 0, 0), (2, 0, 0)], 0, 0.0, [wide], p).blocked  # > max_offset
    on_goal = [(1.9, -0.1), (2.1, -0.1), (2.1, 0.1), (1.9, 0.1)]
    assert "goal" in plan_detours([(0, 0, 0), (2, 0, 0)], 0, 0.0, [on_goal], p).reason


def test_sightings_merge_into_one_confirmed_obstacle():
    m = ObstacleMap(AvoidParams(min_hits=3))
    assert not m.add_sightings((0, 0, 0), [(0.95, 0.0, 0.3)])
    assert not m.add_sightings((0.1, 0, 0), [(0.86, 0.01, 0.3)])
    assert m.add_sightings((0.2, 0, 0.1), [(0.76, -0.07, 0.3)])
    assert len(m.confirmed()) == 1
    hull = m.confirmed()[0]
    assert min(v[0] for v in hull) == pytest.approx(0.95, abs=0.02)
    # Too near (legs), too narrow (seams) or too far: ignored.
    assert not m.add_sightings((0, 0, 0), [(0.2, 0.0, 0.3), (1.0, 0.5, 0.01), (3.0, 0, 0.3)])
    assert len(m.items) == 1
    poly = face_polygon(1.0, 1.0, math.pi / 2, 0.5, 0.0, 0.2, 0.1)  # facing +y
    assert min(v[1] for v in poly) == pytest.approx(1.5)
    assert max(v[1] for v in poly) == pytest.approx(1.6)


def test_navigator_walks_around_a_box_it_sees():
    from ragno.robot.plane import polygon_distance, robot_footprint, transform

    nav = Navigator(FollowParams(), AvoidParams(half_width=0.16, margin=0.08))
    nav.set_path([(2.0, 0.0, 0.0)])
    x = y = yaw = 0.0
    clearance, widest = math.inf, 0.0
    for _ in range(800):
        c, s = math.cos(yaw), math.sin(yaw)
        fx, fy = 0.95 - x, -y  # the face's centre, body frame
        bx, by = c * fx + s * fy, -s * fx + c * fy
        if bx > 0.4 and abs(math.atan2(by, bx)) < 0.5:  # in the camera's view
            nav.observe((x, y, yaw), [(bx, by, 0.3)])
        vx, vy, wz = nav.command(x, y, yaw)
        if not nav.active:
            break
        x += (c * vx - s * vy) * 0.1
        y += (s * vx + c * vy) * 0.1
        yaw += wz * 0.1
        widest = max(widest, abs(y))
        clearance = min(clearance, polygon_distance(transform(robot_footprint(), x, y, yaw), BOX))
    assert not nav.active and math.hypot(x - 2.0, y) < 0.05
    assert widest > 0.3 and clearance > 0.03
    assert nav.max_offset == pytest.approx(0.39)


def test_navigator_stops_when_blocked():
    nav = Navigator(FollowParams(), AvoidParams(min_hits=1, max_offset=0.3))
    nav.set_path([(2.0, 0.0, 0.0)])
    nav.observe((0.0, 0.0, 0.0), [(0.9, 0.0, 1.0)])  # a 1 m wide wall 0.9 m ahead
    assert nav.command(0.0, 0.0, 0.0) == (0.0, 0.0, 0.0)
    assert nav.blocked and nav.active and nav.plan_changed


def test_pose_history_finds_the_pose_of_a_frame():
    h = PoseHistory(keep_s=1.0)
    for k in range(30):
        h.add(k * 0.1, k * 0.01, 0.0, 0.0)
    assert h.at(2.5)[0] == pytest.approx(0.25)
    assert h.at(5.0) is None and h.at(0.5) is None  # beyond the tolerance; forgotten
