"""Several edges in one climb: the staircase model (`ragno.gait.edges`), what landings and a
stopped front foot teach it, and the climb sequence over stairs on a perfect robot whose
feet the steps' faces stop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ragno.gait import edges
from ragno.gait import stepplan as sp
from ragno.gait.edges import Edge
from ragno.robot import kinematics
from ragno.robot.geometry import ROBOT, neutral_stance

R = ROBOT.foot_radius


def stairs(xs, rise) -> Edge:
    """The true ground: a step of `rise` (one for all, or one each; < 0: down) at each x."""
    rises = list(rise) if isinstance(rise, tuple) else [rise] * len(xs)
    e = Edge(xs[0], rises[0], found=True)
    for k, x in enumerate(xs[1:], 1):
        e.add(x, sum(rises[: k + 1]), found=True)
    return e


def test_the_ground_of_a_staircase():
    e = stairs([0.2, 0.5, 0.8], 0.05)
    xy = np.array([[0.1, 0.0], [0.3, 0.0], [0.6, 0.1], [0.9, -0.1]])
    assert e.ground(xy) == pytest.approx([0.0, 0.05, 0.10, 0.15])
    assert list(e.tread(xy)) == [0, 1, 2, 3]
    # the nearest edge ahead of each point; past them all, past the last
    assert e.ahead(xy) == pytest.approx([-0.1, -0.2, -0.2, 0.1])
    assert e.bases() == pytest.approx([0.0, 0.05, 0.10])
    assert e.last.x == 0.8
    crossed = e.crossed(np.array([0.3, 0.0]), np.array([0.6, 0.0]))
    assert [(c.x, b) for c, b in crossed] == [(0.5, 0.05)]
    assert len(e.crossed(np.array([0.1, 0.0]), np.array([0.6, 0.0]))) == 2


def test_one_edge_is_the_old_model():
    e = Edge(0.2, 0.05)
    xy = np.array([[0.1, 0.0], [0.3, 0.0]])
    assert e.ahead(xy) == pytest.approx(e.dist(xy))
    assert e.last is e and e.lines() == [e]
    assert sp._floor(e, np.zeros((6, 3))) == 0.0


def test_a_landing_within_the_noise_of_a_measured_tread_changes_nothing():
    e = Edge(0.2, 0.05, found=True)
    assert edges.learn(e, (0.3, 0.0, 0.062), "lm") == ""  # 12 mm: the readings' noise
    assert (e.x, e.height, e.more) == (0.2, 0.05, [])


def test_the_first_foot_on_a_tread_tells_its_height_or_that_its_edge_is_further():
    e = Edge(0.2, 0.08)  # a guess
    assert "further on" in edges.learn(e, (0.21, 0.0, 0.003), "rf")  # level with below
    assert e.x == pytest.approx(0.21 + 2 * R) and not e.found
    assert "found the top at 52 mm" in edges.learn(e, (0.3, 0.0, 0.052), "rf")
    assert e.found and e.height == pytest.approx(0.052)


def test_landings_on_another_tread_move_the_edges_or_add_one():
    e = stairs([0.2, 0.5], 0.05)
    # on the second tread's height before its edge: that edge is nearer
    assert "nearer" in edges.learn(e, (0.46, 0.0, 0.10), "lf")
    assert e.more[0].x == pytest.approx(0.46 - 2 * R)
    # on the first tread's height past the second edge: it is further on
    assert "further on" in edges.learn(e, (0.47, 0.0, 0.05), "lf")
    assert e.more[0].x == pytest.approx(0.47 + 2 * R)
    # higher than the last tread: a further step just behind the foot
    assert "further step" in edges.learn(e, (0.9, 0.0, 0.15), "rf")
    assert e.last.x == pytest.approx(0.9 - 2 * R) and e.last.height == pytest.approx(0.15)


def test_a_further_edge_is_guessed_a_little_higher_than_the_last_step():
    e = Edge(0.2, 0.05, found=True)
    new = edges.found_ahead(e, 0.45, most=0.08)
    assert new.x == pytest.approx(0.45 + R)
    assert new.height == pytest.approx(0.05 + 0.05 + edges.AGAIN)
    assert not new.found
    # nothing measured yet: the most
    assert edges.found_ahead(Edge(0.2, 0.08), 0.45, most=0.08).height == pytest.approx(0.16)


def test_footholds_keep_off_every_edges_strips():
    e = stairs([0.2, 0.5], 0.05)
    on_top = np.array([0.51, 0.1, 0.0])  # 10 mm past the second edge: its corner
    assert not sp._off_strips(on_top.copy(), e)
    below = np.array([0.47, 0.1, 0.0])  # 30 mm before it: pulled back off its low strip
    assert sp._off_strips(below, e)
    assert below[0] == pytest.approx(0.5 - sp.EDGE_KEEP_LOW - 1e-3)
    path = sp.swing_path(np.array([0.4, 0.1, 0.05 + R]), np.array([0.55, 0.1, 0.1 + R]), e)
    assert path[:, 2].max() == pytest.approx(0.1 + R + sp.APEX)  # over the second step


# ---------------------------------------------------------------- the sequence on stairs


def _held(fc, true: Edge, prev):
    """The feet (C) where the true steps let them be: a foot coming at a step's face from in
    front of it is held at the face; one coming down from above it stands on its top."""
    m = fc.copy()
    for e, base in zip(true.lines(), true.bases(), strict=True):
        if e.height <= base:
            continue  # a drop has no face
        inside = (m[:, 2] - R < e.height - 1e-4) & (m[:, 0] + R > e.x)
        inside &= true.ground(m[:, :2]) >= e.height - 1e-9  # on its tread, not past a drop
        above = np.zeros(6, bool)
        if prev is not None:
            above = (prev[:, 2] - R >= e.height - 2e-3) & (prev[:, 0] + R > e.x)
        on = inside & above
        m[on, 2] = e.height + R
        face = inside & ~on & (m[:, 0] < e.x + 0.05)
        m[face, 0] = e.x - R
    return m


def _perfect_stairs(xs, rise: float, t_max: float = 400.0, dt: float = 0.02):
    """The climb sequence on a perfect robot (the body where the sequence puts it, the
    measured feet held by the true steps' faces, the switches closed on the true ground):
    the front right foot stopped at the first edge. Returns (sequence, least clearance over
    the true ground, least margin, the truth)."""
    from ragno.gait.climbseq import ClimbSequence

    fb = neutral_stance()
    fb[:, 2] = -ROBOT.body_height + R
    true = stairs(xs, rise)
    ground = np.ones(6, bool)
    ground[3] = False
    foot = fb[3].copy()
    foot[0], foot[2] = xs[0] - R, foot[2] + 0.02
    seq = ClimbSequence(fb, ground, 3, True, foot, back_to=fb[3])
    return (seq, *_perfect_run(seq, true, t_max, dt), true)


def _perfect_run(seq, true: Edge, t_max: float = 400.0, dt: float = 0.02):
    """Run a climb sequence on the perfect robot over the true ground (in its C frame) to
    its end: (least clearance over the true ground, least margin)."""
    contacts, meas = np.ones(6, bool), None
    least_clr, least_margin, t = math.inf, math.inf, 0.0
    while t < t_max and (seq.state == "running" or (seq.state == "over" and not seq.finished)):
        feet_b, swinging, _ = seq.tick(dt, contacts, meas)
        fc = sp.to_c(feet_b, seq.pose)
        mc = _held(fc, true, None if meas is None else sp.to_c(meas, seq.pose))
        meas = sp.to_body(mc, seq.pose)
        contacts = mc[:, 2] <= true.ground(mc[:, :2]) + R + 1e-4
        least_clr = min(least_clr, float(sp.clearance(seq.pose[None], true)[0]))
        q = kinematics.joints_from_feet_body(feet_b)
        least_margin = min(least_margin, float(sp.margin(q, fc, ~swinging, seq.pose)))
        t += dt
    return least_clr, least_margin


@pytest.mark.slow  # ~15 s on a quiet machine, minutes on a loaded one
@pytest.mark.parametrize("rise", [0.04, 0.06])
def test_a_perfect_robot_climbs_stairs_finding_each_edge_on_its_way(rise):
    """Three steps on 0.3 m treads (the robot's feet span 0.28 m: a tread never holds it
    whole): every edge past the first found by a front foot stopped at its face, every
    tread's height by the first foot on it; over with every foot on the top tread, the
    body never nearer the true steps than the plan's clearance, the margin kept."""
    xs = (0.19, 0.49, 0.79)
    seq, clr, margin, true = _perfect_stairs(xs, rise)
    assert seq.state == "over", seq.events
    lines = seq.edge.lines()
    assert len(lines) == len(xs)
    for got, want in zip(lines, true.lines(), strict=True):
        assert got.found
        assert got.height == pytest.approx(want.height, abs=0.003)
        assert got.x == pytest.approx(want.x, abs=0.02)
    assert (true.tread(seq.feet[:, :2]) == len(xs)).all()  # every foot on the top tread
    assert sp.done(seq.pose, seq.feet, true.last)
    assert clr > 0.004 and margin > 0.01


# ---------------------------------------------------------------- a fresh climb


def test_passed_edges_are_carried_with_the_body_and_read_in_a_new_frame():
    e = stairs([0.2, 0.5], 0.05)
    pose = np.array([0.6, 0.173, 0.0, 0.0])  # over both, level
    passed = edges.Passed.of(e, lambda p: sp.to_body(p, pose))
    assert passed.heights == pytest.approx([-0.05, 0.0]) and passed.base == pytest.approx(-0.1)
    passed.carry(np.array([0.05, 0.0, 0.0]), 2.0)  # the body walked 0.1 m on
    lines = passed.lines_c(lambda p: sp.to_c(p, np.zeros(4)))
    assert [x for x, _, _ in lines] == pytest.approx([0.2 - 0.7, 0.5 - 0.7])
    assert np.array([(b, h) for _, b, h in lines]) == pytest.approx(
        np.array([(-0.1, -0.05), (-0.05, 0.0)])
    )
    assert not passed.far()
    passed.carry(np.array([0.1, 0.0, 0.0]), 10.0)
    assert passed.far()


def test_a_fresh_climb_keeps_the_passed_edges_its_feet_are_near():
    passed = edges.Passed.of(stairs([0.2, 0.5], 0.05), lambda p: sp.to_body(p, np.zeros(4)))
    feet = np.zeros((6, 3))
    feet[:, 0] = [0.75, 0.6, 0.47, 0.75, 0.6, 0.52]  # the rear ones near the second edge
    got = edges.inherit(passed, lambda p: p, feet, np.ones(6, bool), new_x=0.78)
    # the first edge is more than KEEP_BEHIND behind every foot: the ground before the
    # second is the new zero
    assert len(got.lines()) == 1 and got.found
    assert (got.x, got.height) == pytest.approx((0.5, 0.05))
    assert edges.inherit(passed, lambda p: p, feet + [0.5, 0, 0], np.ones(6, bool), 1.3) is None
    # the rear right foot stands past the line, 20 mm: the line may be further on (the
    # robot slid back under the plan), up to just behind it; the left one is behind it
    said = edges.as_far_as_the_feet(got, feet[:, :2])
    assert said and got.x == pytest.approx(0.52 - 1e-3)
    assert edges.as_far_as_the_feet(got, feet[:, :2]) == []  # there already


def test_a_fresh_climb_starts_on_the_treads_of_the_last():
    """A fresh climb whose rear feet stand behind the last climb's edge (on the tread before
    it) counts the body's height over that lower tread and keeps the edge in its model,
    with the edge the front foot found past it."""
    from ragno.gait.climbseq import ClimbSequence

    fb = neutral_stance()
    h = ROBOT.body_height
    fb[:, 2] = -h + R
    fb[[2, 5], 2] -= 0.05  # the rear feet on the lower tread
    # the last climb's edge 20 mm ahead of the rear feet, where the model still has it
    edge_x = float(fb[2, 0]) + 0.02
    old = Edge(edge_x, 0.05, found=True)
    passed = edges.Passed.of(old, lambda p: sp.to_body(p, np.array([0.0, h + 0.05, 0, 0])))
    ground = np.ones(6, bool)
    ground[3] = False
    foot = fb[3].copy()
    foot[0] += 0.04
    seq = ClimbSequence(fb, ground, 3, True, foot, back_to=fb[3], passed=passed)
    lines = seq.edge.lines()
    assert len(lines) == 2 and lines[0].found and not lines[1].found
    assert lines[0].height == pytest.approx(0.05)
    assert lines[0].x > edge_x - 1e-9  # never moved back
    assert lines[1].x == pytest.approx(float(foot[0]) + R)
    assert lines[1].height == pytest.approx(0.05 + 0.05 + edges.AGAIN)
    assert seq.pose[1] == pytest.approx(h + 0.05, abs=1e-6)  # over the lower tread
    assert (seq.edge.tread(seq.feet[[2, 5], :2]) == 0).all()


@pytest.mark.slow  # ~30 s a case on a quiet machine, minutes on a loaded one
@pytest.mark.parametrize("tread, slide", [(0.35, 0.0), (0.40, 0.03)])
def test_a_perfect_robot_climbs_stairs_of_long_treads_climb_after_climb(tread, slide):
    """Treads longer than one climb reaches: the first climb is over short of the second
    edge, the gait walks on until a front foot is stopped by the next face (the robot
    sliding `slide` back meanwhile, which its carried edges do not see), and a fresh climb
    starts from the edges passed: over every step, the body clear, the margin kept,
    every foot on the top tread in the end."""
    from ragno.gait.climbseq import ClimbSequence

    xs, rise = (0.19, 0.19 + tread, 0.19 + 2 * tread), 0.05
    seq, clr, margin, true = _perfect_stairs(xs, rise)
    climbs, x_world, z_world = 1, 0.0, 0.0  # the C frame's origin in the world
    while seq.state == "over" and true.tread(seq.feet[:, :2] + [x_world, 0]).min() < len(xs):
        assert clr > 0.004 and margin > 0.01, (climbs, clr, margin)
        # walk on: the body straight on, until the front right foot, 40 mm past its
        # neutral point, meets the next face
        body_x = x_world + float(seq.pose[0])
        top = float(true.ground(np.array([[body_x, 0.0]]))[0])
        face = min(e.x for e in true.lines() if e.x > body_x + 0.1)
        fb = neutral_stance()
        walk = face - R - (body_x + float(fb[3, 0]) + 0.04)
        passed = edges.Passed.of(seq.edge, lambda p, pose=seq.pose: sp.to_body(p, pose))
        passed.carry(np.array([walk, 0.0, 0.0]), 1.0)
        body_x += walk - slide
        body_z = top + ROBOT.body_height
        world_xy = fb[:, :2] + [body_x, 0.0]
        fb[:, 2] = true.ground(world_xy) + R - body_z
        foot = fb[3].copy()
        foot[0] = face - R - body_x  # stopped at the face (where it truly is)
        foot[2] += 0.02
        ground = np.ones(6, bool)
        ground[3] = False
        seq = ClimbSequence(fb, ground, 3, True, foot, back_to=fb[3], passed=passed)
        climbs += 1
        x_world, z_world = body_x, body_z - float(seq.pose[1])
        here = Edge(true.x - x_world, true.height - z_world, found=True)
        for e in true.more:
            here.add(e.x - x_world, e.height - z_world, found=True)
        clr, margin = _perfect_run(seq, here)
        assert climbs <= len(xs), seq.events
    assert seq.state == "over", seq.events
    assert climbs >= 2 and any("of the last climb behind" in ev for ev in seq.events)
    assert clr > 0.004 and margin > 0.01
    assert (true.tread(seq.feet[:, :2] + [x_world, 0]) == len(xs)).all()


# ---------------------------------------------------------------- real time


def test_a_front_foots_lag_is_judged_against_the_command_the_reading_stands_for():
    """In real time the robot executes an older command than the last one sent (`plan_t`):
    a foot exactly where that command put it has no lag, though the last command is 30 mm
    on; without plan_t (lockstep) the last command is the one executed."""
    from ragno.gait import GaitEngine, GaitSettings, Sensors

    eng = GaitEngine(GaitSettings(climb=True))
    c0 = kinematics.feet_body(kinematics.standing_joints())
    c1 = c0.copy()
    c1[3, 0] += 0.03  # the next command moves the front right foot 30 mm on
    sn = Sensors(joints=kinematics.standing_joints())  # the robot: still at c0
    eng.feet = c0
    eng._measure(sn, 0.00, None)
    eng.feet = c0  # tick 0 sends c0
    eng._measure(sn, 0.02, None)
    eng.feet = c1  # tick 1 sends c1
    eng._measure(sn, 0.04, 0.00)  # the robot, a tick behind, was executing tick 0's c0
    assert eng._lag[3] == pytest.approx(0.0, abs=1e-9)
    eng._measure(sn, 0.06, None)  # judged against the last command sent instead
    assert eng._lag[3] == pytest.approx(0.03, abs=1e-6)


# ---------------------------------------------------------------- below a far edge


def _landing(front_dz: float, lift_dz: float, plane_slope: float):
    """An engine (climbing on) whose front right swing foot closes its switch at front_dz
    (above the nominal ground), lifted from lift_dz, the stance plane sloping plane_slope
    down ahead: whether that is read as an edge up."""
    from ragno.gait import GaitEngine, GaitSettings

    eng = GaitEngine(GaitSettings(climb=True))
    eng.reset()
    gz = eng.ground_z()
    eng.sched.swing[3] = True
    eng.lift_from[3] = eng.feet[3] + [0.0, 0.0, lift_dz]
    eng.aep[3] = eng.feet[3] + [0.04, 0.0, 0.0]
    # the plane through the stance feet: high behind (the rear feet still on a top), low
    # ahead; its dz at the aim
    eng.terrain.plane = np.array([0.0, -plane_slope, 0.0])
    eng.terrain.dz[:] = lift_dz  # the front and middle feet down on the ground it lifted from
    eng.terrain.dz[[2, 5]] = lift_dz + 0.05 * (plane_slope > 0)
    meas = eng.feet.copy()
    meas[3, 2] = gz + front_dz
    eng._meas = meas
    return eng._above_ground(3), eng.terrain.predict(eng.aep[3, :2])


def test_a_front_foot_landing_level_with_where_it_lifted_below_a_drop_is_no_edge():
    """Below a block's far edge, the rear feet still on its top, the plane through the
    stance feet aims a front foot below the lower ground: landing level with where it
    lifted from (the lower ground) is no edge up; before, that started a climb there. A
    landing 20 mm above both is one."""
    edge, aim = _landing(front_dz=-0.02, lift_dz=-0.02, plane_slope=0.35)
    assert aim < -0.02 - 0.015  # aimed more than EDGE_MIN below the ground it is on
    assert not edge
    edge, _ = _landing(front_dz=0.0, lift_dz=-0.02, plane_slope=0.35)
    assert edge
    edge, _ = _landing(front_dz=0.02, lift_dz=0.0, plane_slope=0.0)  # flat: a step up
    assert edge
