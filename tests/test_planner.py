"""The planner's path follower reaches goals; the service follows a path over real Zenoh."""

from __future__ import annotations

import math

import pytest
from conftest import wait_until
from ragno.services.planner.follow import CommandHold, FollowParams, PathFollower

from ragno.cli.params import alive
from ragno.msgs import BodyPose, GaitPhase, LegPhase, Path, Waypoint, keys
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


def _off_path(x, y, path):
    """Distance from (x, y) to the polyline from the origin through `path`."""
    pts, best = [(0.0, 0.0)] + [(w[0], w[1]) for w in path], math.inf
    for (ax, ay), (bx, by) in zip(pts, pts[1:], strict=False):
        dx, dy = bx - ax, by - ay
        t = max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)))
        best = min(best, math.hypot(x - ax - t * dx, y - ay - t * dy))
    return best


@pytest.mark.parametrize("turn_deg", [30, 52, 90, 120, -75])
def test_the_follower_rounds_a_corner_close_to_the_route(turn_deg):
    """The route keeps its clearance up to its corners; a follower that aims at the next
    corner once within the lookahead of this one cuts it by up to lookahead x sin(turn)
    (0.13 m at 90 deg, more than the 0.08 m clearance). Along the path it stays within a
    third of the lookahead."""
    th = math.radians(turn_deg)
    path = [(1.0, 0.0, 0.0), (1.0 + math.cos(th), math.sin(th), 0.0)]
    f = PathFollower(FollowParams())
    f.set_path(path)
    x, y, yaw, worst = 0.0, 0.0, 0.0, 0.0
    for _ in range(3000):
        vx, vy, wz = f.command(x, y, yaw)
        if f.done:
            break
        c, s = math.cos(yaw), math.sin(yaw)
        x, y, yaw = x + (c * vx - s * vy) * 0.02, y + (s * vx + c * vy) * 0.02, yaw + wz * 0.02
        worst = max(worst, _off_path(x, y, path))
    assert f.done and math.hypot(x - path[-1][0], y - path[-1][1]) < 0.035
    assert worst < FollowParams().lookahead / 3, worst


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


def test_a_command_within_the_hold_is_the_last_one_sent_again():
    hold = CommandHold((0.01, 0.01, 0.05))
    assert hold((0.1, 0.0, 0.2)) == (0.1, 0.0, 0.2)
    assert hold((0.105, 0.004, 0.24)) == (0.1, 0.0, 0.2)  # within: the same again
    assert hold((0.105, 0.004, 0.26)) == (0.105, 0.004, 0.26)  # wz moved 0.06: sent
    assert hold((0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)  # a stop always goes out
    assert hold((0.005, 0.0, 0.0)) == (0.005, 0.0, 0.0)  # and the first move after it
    assert hold.held == 1


def test_a_held_command_still_follows_a_curved_path_to_its_goal():
    """Pure pursuit through the hold: the goal is reached as closely, with a small fraction
    of the distinct commands (each a stride-limiter evaluation in the gait)."""
    path = [(0.5, 0.0, 0.0), (0.8, 0.4, 0.0), (0.6, 0.9, 0.0), (0.0, 1.0, 0.0)]
    for hold, most_distinct in ((CommandHold((0.0, 0.0, 0.0)), None), (CommandHold(), 0.5)):
        f, x, y, yaw, sent = PathFollower(FollowParams()), 0.0, 0.0, 0.0, []
        f.set_path(path)
        for _ in range(600):
            vx, vy, wz = hold(f.command(x, y, yaw))
            if f.done:
                break
            sent.append((vx, vy, wz))
            c, s = math.cos(yaw), math.sin(yaw)
            x, y, yaw = x + (c * vx - s * vy) * 0.1, y + (s * vx + c * vy) * 0.1, yaw + wz * 0.1
        assert f.done and math.hypot(x, y - 1.0) < 0.035
        if most_distinct is not None:
            assert len(set(sent)) < most_distinct * len(sent), (len(set(sent)), len(sent))


def test_planner_service_follows_a_path(start_service, zsession, robot_name):
    # these poses carry no stamps (robot time stands still): no standing for the gyro first
    svc = start_service("planner", "--rate-hz", "20", "--start-still-s", "0")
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
    # in real time a path waits for the gait to stand up (its gait/phase says when)
    for standing_up in (True, False):
        msg = GaitPhase(standing_up=standing_up, legs=[LegPhase()] * 6)
        msg.header.seq = 1
        phase = msg.SerializeToString()
        for _ in range(5 if standing_up else 20):
            zsession.put(keys.GAIT_PHASE.expr(robot_name), phase)
            zsession.put(keys.STATE_ODOM.expr(robot_name), pose.SerializeToString())
            if wait_until(lambda: len(cmds) >= 3, 0.1):
                break
        if standing_up:
            assert not cmds, svc.output()
    assert len(cmds) >= 3, svc.output()
    assert cmds[-1].vx > 0.05 and abs(cmds[-1].vy) < 1e-6
    # At the goal: one zero command, then silence.
    pose.x = 1.0
    for _ in range(10):
        zsession.put(keys.GAIT_PHASE.expr(robot_name), phase)
        zsession.put(keys.STATE_ODOM.expr(robot_name), pose.SerializeToString())
        if wait_until(lambda: cmds[-1].vx == 0.0, 0.1):
            break
    assert cmds[-1].vx == 0.0 and cmds[-1].vy == 0.0, svc.output()
    n = len(cmds)
    assert not wait_until(lambda: len(cmds) > n, 0.4)
    assert "goal reached" in svc.output()
    sub.undeclare()
    assert svc.terminate()[0] == 0


# --------------------------------------------- the map and routes: tests/test_nav.py
from ragno.services.planner.navigate import PoseHistory  # noqa: E402


def test_pose_history_finds_the_pose_of_a_frame():
    h = PoseHistory(keep_s=1.0)
    for k in range(30):
        h.add(k * 0.1, k * 0.01, 0.0, 0.0)
    assert h.at(2.5)[0] == pytest.approx(0.25)
    assert h.at(5.0) is None and h.at(0.5) is None  # beyond the tolerance; forgotten


def test_the_fused_pose_corrects_the_odometry_from_its_own_stamp_on():
    from ragno.services.planner.fused import FusedPose

    f = FusedPose()
    # The odometry reads 10 % short and 0.1 rad off; the fused pose (truth here) comes late.
    for k in range(60):
        t = k * 0.02
        f.on_odometry(t, 0.9 * 0.1 * t, 0.0, 0.1)
    f.on_fused(0.6, 0.06, 0.0, 0.0)
    f.update(cutoff=0.5)
    assert f.apply(0.054, 0.0, 0.1) == (0.054, 0.0, 0.1)  # stamped after the cutoff: unused
    f.update(cutoff=0.7)
    x, y, yaw = f.apply(0.9 * 0.1 * 0.6, 0.0, 0.1)  # the odometry of the fused stamp
    assert (x, y, yaw) == pytest.approx((0.06, 0.0, 0.0), abs=1e-9) and f.used == 1
    x2, _, _ = f.apply(0.9 * 0.1 * 1.0, 0.0, 0.1)  # 0.036 m of odometry later
    assert x2 == pytest.approx(0.06 + 0.036 * math.cos(0.1), abs=1e-9)
    f.on_fused(5.0, 1.0, 1.0, 0.0)  # no odometry of that stamp (kept 3 s): skipped
    f.update(cutoff=6.0)
    assert f.used == 1
