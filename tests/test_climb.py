"""Climbing pieces: footholds, the step-over swing, the walk-plane posture, the reach model's
posture search, and the climbing engine on a perfect robot (no switches: nothing changes)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from kinsim import walk

from ragno.gait import walkplane
from ragno.gait.foothold import CLEARANCE, Footholds, StepOver
from ragno.gait.settings import GaitSettings
from ragno.robot import kinematics, reach
from ragno.robot.geometry import neutral_stance


def test_footholds_follow_the_body_and_the_terrain_offsets():
    h = Footholds()
    h.add((0.20, 0.10), 0.08)
    h.add((0.20, 0.101), 0.081)  # the same place again: replaced, not doubled
    assert len(h.pts) == 1
    h.carry(np.array([0.1, 0.0, 0.0]), 0.5)  # the body walked 5 cm on
    assert h.pts[0, :2] == pytest.approx([0.15, 0.101])
    h.shift(0.01, 0.1, 0.0)  # the posture moved the offsets by 0.01 + 0.1 x
    assert h.pts[0, 2] == pytest.approx(0.081 + 0.01 + 0.015)
    # near it, a step off the plane: that height; far from it, or on the plane: the plane
    assert h.expected((0.16, 0.10), 0.0) == pytest.approx(h.pts[0, 2])
    assert h.expected((0.30, 0.10), 0.0) == 0.0
    assert h.expected((0.16, 0.10), h.pts[0, 2] - 0.005) == pytest.approx(h.pts[0, 2] - 0.005)
    # uneven ground: the nearest foothold within HOLD_NEAR, even near the plane
    assert h.expected((0.21, 0.10), h.pts[0, 2] - 0.005, uneven=True) == h.pts[0, 2]
    h.carry(np.array([1.0, 0.0, 0.0]), 1.0)  # far behind now: forgotten
    assert len(h.pts) == 0


def test_step_over_backs_off_rises_crosses_and_comes_down():
    so = StepOver((0.15, -0.13, 0.01), (0.19, -0.13, 0.01), 0.09, bumped=True)
    assert so.back[0] < 0.15  # backed off the edge it met
    ps = [so.step(0.02, ready=False) for _ in range(60)]
    assert so.phase == "rise" and ps[-1][2] == pytest.approx(0.09)  # up, waiting
    assert ps[-1][0] == pytest.approx(so.back[0])
    zs = []
    while so.phase != "descend":
        zs.append(so.step(0.02, ready=True)[2])
    assert min(zs) >= 0.09 - 1e-9  # across at the apex
    assert so.p[:2] == pytest.approx([0.19, -0.13])
    for _ in range(100):
        so.step(0.02, ready=True)
    assert so.below_expected  # down past the expected ground, feeling for it


def test_step_over_makes_do_when_the_posture_does_not_come():
    so = StepOver((0.15, -0.13, 0.0), (0.19, -0.13, 0.0), 0.09, bumped=False)
    for _ in range(20):
        so.step(0.02, ready=False)
    for _ in range(200):
        so.stuck(0.02)  # the apex out of reach for good
    assert so.phase in ("cross", "descend") and so.apex < 0.09


def test_uneven_and_the_climb_posture_settle():
    feet = neutral_stance()
    dz = np.zeros(6)
    stance = np.ones(6, bool)
    assert not walkplane.uneven(dz, feet, stance, np.zeros(3))
    dz[0] = 0.08  # one front foot up a step
    assert walkplane.uneven(dz, feet, stance, np.zeros(3))
    c = walkplane.ClimbPosture()
    c.want(0.1, -0.2)
    assert c.climbing and c.dz == walkplane.DZ_MAX
    c.update(0.5, busy=False, uneven=True)
    c.update(walkplane.SETTLE, busy=False, uneven=False)
    assert not c.climbing and c.dz == 0.0


def test_posture_for_raises_and_pitches_only_as_needed():
    feet = neutral_stance()
    feet[:, 2] = -0.065
    stance = np.ones(6, bool)
    stance[0] = False
    p = feet[0].copy()
    p[2] = -0.05  # 15 mm up: reachable as it stands
    assert reach.posture_for(feet, stance, 0, [p]) == (0.0, 0.0)
    p[2] = 0.01  # 75 mm over the ground: nose up
    dz, pitch = reach.posture_for(feet, stance, 0, [p])
    assert pitch < 0
    moved = reach.moved_points(np.vstack([feet, p]), dz, pitch)[0]
    pose = moved[:6].copy()
    pose[0] = moved[6]
    assert kinematics.joints_from_feet_body(pose, raise_on_error=False)[1].all()
    p[2] = 0.2  # far above the hips: nothing does it
    assert reach.posture_for(feet, stance, 0, [p]) is None


def test_climb_is_off_by_default_and_a_setting():
    assert GaitSettings().climb is False
    assert GaitSettings().updated({"climb": True}, source="t").climb is True


def test_a_perfect_robot_walks_the_same_with_climbing_on():
    """No switches, no pots lagging: no edge is ever met, so climbing changes nothing."""
    cmds = [(0.0, {"velocity": (0.04, 0.0, 0.0)})]
    a = walk(GaitSettings(gait="wave"), cmds, duration=4.0)
    b = walk(GaitSettings(gait="wave", climb=True), cmds, duration=4.0)
    assert np.array_equal(a.q, b.q)
    assert math.isfinite(a.margin.min()) and a.margin.min() > 0


def test_clearance_constant_is_sane():
    assert 0.005 <= CLEARANCE <= 0.03


def test_climb_is_a_start_setting_of_a_scenario():
    from ragno.scenario import ScenarioError, parse_scenario

    base = "name: x\nduration: 1\ngait: {type: wave, climb: true}\n"
    assert parse_scenario(base).gait.params == {"climb": True}
    with pytest.raises(ScenarioError, match="climb is set in the top-level gait only"):
        parse_scenario(base + "timeline:\n  - {t: 0.5, gait: {climb: false}}\n")


# ---------------------------------------------------------------- the climb sequence


def _perfect_climb(height: float, edge_x: float = 0.19, dt: float = 0.02):
    """A ClimbSequence on a perfect robot (the body where the sequence puts it, switches
    closed on the ground): the front right foot stopped at the edge (or over no ground).
    Returns (sequence, least clearance, least margin over the ticks, the true edge)."""
    from ragno.gait import stepplan as sp
    from ragno.gait.climbseq import ClimbSequence
    from ragno.robot.geometry import ROBOT

    r = ROBOT.foot_radius
    fb = neutral_stance()
    fb[:, 2] = -ROBOT.body_height + r
    true = sp.Edge(edge_x, height)
    ground = np.ones(6, bool)
    ground[3] = False
    foot = fb[3].copy()
    foot[0] = edge_x - r if height > 0 else edge_x + 0.01
    if height > 0:
        foot[2] += 0.02
    seq = ClimbSequence(fb, ground, 3, height > 0, foot, back_to=fb[3])
    contacts = np.ones(6, bool)
    least_clr, least_margin, t = math.inf, math.inf, 0.0
    while t < 150.0 and (seq.state == "running" or (seq.state == "over" and not seq.finished)):
        feet_b, swinging, _ = seq.tick(dt, contacts, None)
        fc = sp.to_c(feet_b, seq.pose)
        contacts = fc[:, 2] <= true.ground(fc[:, :2]) + r + 1e-4
        least_clr = min(least_clr, float(sp.clearance(seq.pose[None], true)[0]))
        q = kinematics.joints_from_feet_body(feet_b)
        least_margin = min(least_margin, float(sp.margin(q, fc, ~swinging, seq.pose)))
        t += dt
    return seq, least_clr, least_margin, true


@pytest.mark.slow  # ~10 s each on a quiet machine, over 60 s on a loaded one
@pytest.mark.parametrize("height", [0.05, 0.06])
def test_a_perfect_robot_climbs_a_step_one_leg_at_a_time(height):
    seq, clr, margin, true = _perfect_climb(height)
    assert seq.state == "over", seq.events
    assert seq.edge.height == pytest.approx(height, abs=0.003)  # found by the first foot
    from ragno.gait import stepplan as sp

    assert (true.dist(seq.feet[:, :2]) > 0).all()  # every foot on the top
    assert np.allclose(seq.feet[:, 2], height + 0.008, atol=0.002)
    assert sp.done(seq.pose, seq.feet, true)  # and the whole body over it
    assert clr > 0.004 and margin > 0.01


@pytest.mark.slow
def test_the_rear_legs_reach_over_a_006_step_but_not_a_007_one():
    """The limit the geometry sets: a rear foot crosses the edge only while the body's
    rear end is behind it (with it over the top, the body clear, the rear hips are too
    high for a foot on the lower ground), i.e. reaching ahead of its hip, where the hip's
    yaw range stops it. Checked over body poses and crossing steps."""
    from ragno.gait import stepplan as sp

    def crossings(h):
        e = sp.Edge(0.17, h)
        n = 0
        for bx in np.arange(0.22, 0.32, 0.01):
            g = sp._grid(bx, None)
            clear = sp.clearance(g, e) >= 0.005
            for back in (0.05, 0.06, 0.08):
                for y in (-0.111, -0.136):
                    start, tgt = np.array([0.17 - back, y, 0.008]), np.array([0.19, y, h + 0.008])
                    n += int((sp.swing_reachable(sp.swing_path(start, tgt, e), g, 5) & clear).sum())
        return n

    assert crossings(0.06) > 0
    assert crossings(0.07) == 0


# ---------------------------------------------------------------- on the stack


EDGES_M = (0.40, 0.45, 0.50)  # the 0.05 m step's edge ahead of the start, three approaches


@pytest.mark.slow
def test_the_stack_climbs_a_005_step_in_lockstep(tmp_path):
    """`ragno run --lockstep` on terrain-step-up-05 with its edge at three distances (the
    climb sequence on): no fall, the margin above 0 on every tick and the body never on the
    edge in every run, and in at least two of the three the whole robot on the top and
    walking on at the end (truth). The climb's one-step-at-a-time plan dead-ends on some
    approaches (a millimetre of difference in where the feet stand when the edge is found
    decides it; docs/gait.md), so one approach alone would test a coin's side."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parent.parent
    ragno = str(Path(sys.executable).with_name("ragno"))
    base = (repo / "scenarios" / "terrain-step-up-05.yaml").read_text()
    runs = []
    for edge in EDGES_M:
        path = tmp_path / f"step-{edge:.2f}.yaml"
        path.write_text(base.replace("at_x: 0.45", f"at_x: {edge}"))
        cmd = [ragno, "run", str(path), "--lockstep", "--json", "--quiet"]
        runs.append((edge, subprocess.Popen(cmd, cwd=repo, stdout=subprocess.PIPE, text=True)))
    climbed = []
    for edge, proc in runs:
        out, _ = proc.communicate(timeout=3600)
        assert proc.returncode == 0, (edge, out[-3000:])
        m = json.loads(out)
        assert not m["fell"], (edge, m)
        assert m["min_stability_margin_m"] > 0.0, (edge, m)
        assert m["min_body_clearance_m"] > 0.0, (edge, m)
        # every foot past the edge: on the top (a robot below it cannot get past it)
        climbed.append(m["final_pose"]["x"] >= edge + 0.20)
    assert sum(climbed) >= 2, dict(zip(EDGES_M, climbed, strict=True))


# ---------------------------------------------------------------- turning for a rear leg


def test_a_turned_body_is_straightened_with_its_feet_re_placed():
    """`climbturn.turn_to` on flat ground (the edge far ahead): a body turned 20 degrees with
    its feet under it turns straight in increments, every swing reachable and every body
    move kept by the feet on the ground; at the end the feet are at their neutral points."""
    from ragno.gait import climbturn
    from ragno.gait import stepplan as sp
    from ragno.robot.geometry import ROBOT

    edge = sp.Edge(1.0, 0.08)
    pose = np.array([0.0, ROBOT.body_height, 0.0, math.radians(20.0)])
    feet = sp.to_c(neutral_stance(), pose)
    feet[:, 2] = ROBOT.foot_radius
    goal = np.array([0.0, ROBOT.body_height, 0.0, 0.0])
    acts, end, end_feet = climbturn.turn_to(pose, feet, edge, goal)
    turns = 0
    for a in acts:
        if isinstance(a, sp.BodyMove):
            assert sp.path_ok(pose, feet, np.ones(6, bool), edge, pose, a.pose)
            assert abs(a.pose[3] - pose[3]) <= climbturn.TURN_STEP + 1e-9
            pose, turns = a.pose, turns + 1
        else:
            five = np.ones(6, bool)
            five[a.leg] = False
            assert sp.swing_reachable(a.path, pose[None], a.leg)[0]
            assert sp.check_poses(pose[None], feet, five, edge).ok[0]
            feet[a.leg] = a.path[-1]
    assert turns == 4 and end[3] == 0.0
    home = sp.to_c(neutral_stance(), end)
    assert np.abs(end_feet[:, :2] - home[:, :2]).max() < 0.005


def test_the_straight_limit_is_the_geometrys():
    """A rear leg crosses 0.06 m with the body straight, not 0.07 m (the test above); the
    climb plan turns the body for it from 0.07 m on, and only then."""
    from ragno.gait import climbturn

    assert climbturn.crosses_straight(0.06)
    assert not climbturn.crosses_straight(0.07)


@pytest.mark.slow  # a minute or more of planning on a loaded machine
@pytest.mark.parametrize("edge_x", [0.16, 0.19])
def test_a_perfect_robot_climbs_a_008_step_both_rear_legs_crossing(edge_x):
    """On a perfect robot, 0.08 m: the front and middle legs cross straight, the first rear
    leg with the body turned (the feet re-placed for the turn), the second with the first
    one's foot kept on the top and itself stepped up to the edge's strip; then the robot
    is over, levelled on the top, the body clear and the margin kept throughout."""
    from ragno.gait import stepplan as sp

    seq, clr, margin, true = _perfect_climb(0.08, edge_x=edge_x)
    assert seq.state == "over", seq.events
    assert (true.dist(seq.feet[:, :2]) > 0).all()  # every foot on the top
    assert np.allclose(seq.feet[:, 2], 0.08 + 0.008, atol=0.002)
    assert sp.done(seq.pose, seq.feet, true)
    assert clr > 0.004 and margin > 0.01


def _crossing_sequence(true_edge_x: float):
    """A climb sequence that knows the 0.08 m top at 0.19 m, its left middle foot about to
    cross onto it; the true edge at true_edge_x. Ticked on a perfect robot until that swing
    is over: (sequence, the swing's start, every commanded foot of the swing)."""
    from ragno.gait import stepplan as sp
    from ragno.gait.climbseq import ClimbSequence
    from ragno.robot.geometry import ROBOT

    r = ROBOT.foot_radius
    fb = neutral_stance()
    fb[:, 2] = -ROBOT.body_height + r
    seq = ClimbSequence(fb, np.ones(6, bool), 3, True)
    seq.edge, seq.planned = sp.Edge(0.19, 0.08, found=True), True
    start = seq.feet[1].copy()
    tgt = np.array([0.19 + sp.EDGE_KEEP + 0.01, start[1], 0.08 + r])
    seq.queue = [sp.Swing(1, sp.swing_path(start, tgt, seq.edge))]
    true = sp.Edge(true_edge_x, 0.08)
    contacts, path = np.ones(6, bool), []
    for _ in range(2000):
        feet_b, swinging, _ = seq.tick(0.02, contacts, None)
        fc = sp.to_c(feet_b, seq.pose)
        contacts = fc[:, 2] <= true.ground(fc[:, :2]) + r + 1e-4
        if not swinging[1] and path:
            break
        if swinging[1]:
            path.append(fc[1])
    return seq, start, np.array(path)


def test_a_foot_that_finds_no_top_goes_back_and_the_edge_moves_on():
    """The plan has the edge 50 mm short of the truth (the body slid back): the crossing
    foot comes down past the known top without a contact, goes back where it lifted from
    (never further down than TOP_SEEK below the top), the edge moves past where it was, and
    the plan is made again; with the edge where the plan has it, the foot lands on the top."""
    from ragno.gait.climbseq import TOP_SEEK
    from ragno.robot.geometry import ROBOT

    r = ROBOT.foot_radius
    seq, start, path = _crossing_sequence(0.24)
    assert any("no ground" in e and "back where it lifted from" in e for e in seq.events)
    over = path[path[:, 0] >= 0.19]  # where the plan had the top: not down the face there
    assert len(over) and over[:, 2].min() >= 0.08 + r - TOP_SEEK - 0.002
    assert np.allclose(seq.feet[1], start, atol=1e-6)  # back on its own ground
    assert seq.edge.x > 0.19 + 0.03 and seq.edge.height == 0.08
    assert seq.swing is None and not seq.queue and not seq.back  # a new plan comes next
    seq, start, path = _crossing_sequence(0.19)
    assert not any("no ground" in e for e in seq.events)
    assert seq.feet[1, 2] == pytest.approx(0.08 + r, abs=1e-3) and seq.edge.x == 0.19


def test_the_plan_is_searched_off_the_tick_in_real_time(monkeypatch):
    """In real time the plan's next step runs in a worker thread: the sequence keeps
    ticking, the robot standing still (no swing, the feet and the body where they were),
    until the answer comes; then it acts on it. In lockstep it is searched in the tick."""
    import threading

    from ragno.gait import stepplan as sp
    from ragno.gait.climbseq import ClimbSequence
    from ragno.robot.geometry import ROBOT

    fb = neutral_stance()
    fb[:, 2] = -ROBOT.body_height + ROBOT.foot_radius
    go, calls = threading.Event(), []

    def slow(pose, feet_c, edge):
        calls.append(threading.current_thread().name)
        assert go.wait(10.0)
        return [sp.BodyMove(np.asarray(pose) + np.array([0.01, 0.0, 0.0, 0.0]))]

    monkeypatch.setattr(sp, "next_actions", slow)
    seq = ClimbSequence(fb, np.ones(6, bool), 3, True)
    seq.planned = True
    first = seq.tick(0.02, np.ones(6, bool), None, background=True)[0]
    for _ in range(20):
        feet, swinging, _ = seq.tick(0.02, np.ones(6, bool), None, background=True)
        assert seq.next_step.running and not swinging.any()
        assert np.array_equal(feet, first) and seq.move_from is None
    go.set()
    for _ in range(500):
        seq.tick(0.02, np.ones(6, bool), None, background=True)
        if seq.move_from is not None:
            break
    assert seq.move_from is not None and calls == ["climb-plan"]
    seq = ClimbSequence(fb, np.ones(6, bool), 3, True)
    seq.planned = True
    seq.tick(0.02, np.ones(6, bool), None)  # lockstep: in the tick, acting at once
    assert seq.move_from is not None and calls[-1] == threading.current_thread().name


@pytest.mark.slow  # ~30 s of a perfect robot's climb
def test_the_first_rear_foot_makes_room_for_the_second():
    """A state a stack run stuck in (0.08 m, lockstep): five feet on the top, the left rear
    one far out (0.21 m), the right rear 70 mm behind the edge, which no goal lets cross
    with that foot where it stands. The left rear foot first steps in on the top's strip,
    then the right one crosses; the rest of the climb goes over on a perfect robot."""
    from ragno.gait import climbturn
    from ragno.gait import stepplan as sp
    from ragno.gait.climbseq import ClimbSequence
    from ragno.robot.geometry import ROBOT

    r = ROBOT.foot_radius
    pose = np.array([0.28795, 0.13, 0.10472, -0.06981])
    feet = np.array(
        [
            [0.4879, 0.1319, 0.1032],
            [0.3458, 0.15, 0.1018],
            [0.2033, 0.2103, 0.0977],
            [0.475, -0.1338, 0.1039],
            [0.3269, -0.1496, 0.1],
            [0.113, -0.1048, 0.0165],
        ]
    )
    edge = sp.Edge(0.18229, 0.08489)
    assert climbturn._turn_cross(5, pose, feet, edge, [0.0], (2,), climbturn.SECOND_DX) is None
    acts = climbturn.turn_cross(5, pose, feet, edge, sp.YAW_CROSS)
    assert acts is not None and isinstance(acts[0], sp.Swing) and acts[0].leg == 2
    assert acts[0].path[-1][1] < feet[2, 1]  # in
    assert edge.dist(acts[-1].path[-1][:2]) > 0 and acts[-1].leg == 5  # then rr crosses
    fb = neutral_stance()
    fb[:, 2] = -ROBOT.body_height + r
    seq = ClimbSequence(fb, np.ones(6, bool), 3, True)
    seq.pose, seq.feet = pose.copy(), feet.copy()
    seq.edge, seq.planned = sp.Edge(edge.x, edge.height, found=True), True
    contacts, t, least_clr = np.ones(6, bool), 0.0, math.inf
    while t < 100.0 and (seq.state == "running" or (seq.state == "over" and not seq.finished)):
        feet_b, _, _ = seq.tick(0.02, contacts, None)
        fc = sp.to_c(feet_b, seq.pose)
        contacts = fc[:, 2] <= edge.ground(fc[:, :2]) + r + 1e-4
        least_clr = min(least_clr, float(sp.clearance(seq.pose[None], edge)[0]))
        t += 0.02
    assert seq.state == "over", seq.events
    assert (edge.dist(seq.feet[:, :2]) > 0).all() and least_clr > 0.004


def test_a_front_foot_far_behind_its_hip_steps_short_of_its_neutral_point():
    """A state a stack run stuck in (0.08 m, lockstep, 160 s): every foot past the edge,
    the front feet 66 mm behind their hips (the body moved on over the top), the rear
    feet's neutral points not yet 20 mm past the edge. A front foot's step to its neutral
    point or beyond is out of its swing's reach; one short of it is not, and from there a
    perfect robot is over."""
    from ragno.gait import stepplan as sp
    from ragno.gait.climbseq import ClimbSequence
    from ragno.robot.geometry import ROBOT

    r = ROBOT.foot_radius
    pose = np.array([0.35295, 0.14, -0.13963, 0.0])
    feet = np.array(
        [
            [0.3865, 0.1332, 0.0994],
            [0.3855, 0.15, 0.1013],
            [0.2555, 0.1392, 0.1019],
            [0.387, -0.1337, 0.1011],
            [0.3853, -0.15, 0.1024],
            [0.2553, -0.1394, 0.1024],
        ]
    )
    edge = sp.Edge(0.18229, 0.08489)
    assert (edge.dist(feet[:, :2]) > 0).all() and not sp.done(pose, feet, edge)
    nxt = sp.next_actions(pose, feet, edge)
    assert nxt is not None
    steps = [a for a in nxt if isinstance(a, sp.Swing)]
    assert steps and steps[0].leg in (0, 3)
    home = sp.to_c(sp._NEUTRAL, pose)
    assert steps[0].path[-1][0] < home[steps[0].leg, 0]  # short of its neutral point
    fb = neutral_stance()
    fb[:, 2] = -ROBOT.body_height + r
    seq = ClimbSequence(fb, np.ones(6, bool), 3, True)
    seq.pose, seq.feet, seq.edge = pose.copy(), feet.copy(), sp.Edge(edge.x, edge.height)
    seq.found = seq.planned = True
    contacts, t = np.ones(6, bool), 0.0
    while t < 60.0 and (seq.state == "running" or (seq.state == "over" and not seq.finished)):
        feet_b, _, _ = seq.tick(0.02, contacts, None)
        fc = sp.to_c(feet_b, seq.pose)
        contacts = fc[:, 2] <= edge.ground(fc[:, :2]) + r + 1e-4
        t += 0.02
    assert seq.state == "over", seq.events


# ---------------------------------------------------------------- re-anchored on the robot


def _standing_sequence(edge_x: float = 0.19, height: float = 0.08):
    """A climb sequence between actions, the top known, the front and middle feet on it,
    the rear ones below, the body where a perfect robot has it."""
    from ragno.gait import stepplan as sp
    from ragno.gait.climbseq import ClimbSequence
    from ragno.robot.geometry import ROBOT

    r = ROBOT.foot_radius
    fb = neutral_stance()
    fb[:, 2] = -ROBOT.body_height + r
    seq = ClimbSequence(fb, np.ones(6, bool), 3, True)
    seq.edge, seq.planned = sp.Edge(edge_x, height, found=True), True
    seq.pose = np.array([0.12, 0.12, math.radians(12.0), 0.0])
    home = sp.to_c(neutral_stance(), seq.pose)
    feet = home.copy()
    feet[:, 2] = seq.edge.ground(feet[:, :2]) + r
    seq.feet = feet
    return seq


def test_the_plan_is_re_anchored_on_the_feet_on_known_ground_and_the_gyro():
    """The robot's body 6 mm lower, pitched 1.5 degrees more and turned 6 degrees more
    than the plan has it (servos exact: the pots read where the joints are): between
    actions the sequence takes the robot's pose from its feet on the lower ground and the
    top and from the gyro, the feet re-expressed under it, the command unchanged then. A
    height error of 20 mm at once is the model's (a foot on a tread it is not on), not the
    plan's drift: left alone."""
    from ragno.gait import climbanchor
    from ragno.gait import stepplan as sp

    seq = _standing_sequence()
    plan = seq.pose.copy()
    true = plan + np.array([0.0, -0.006, math.radians(1.5), math.radians(6.0)])
    world = seq.feet.copy()  # where the feet are
    seq.feet = sp.to_c(sp.to_body(world, true), plan)  # where the plan has them
    seq.feet[:, 2] += 0.002  # and the landings read a little high
    sent = sp.to_body(seq.feet, plan)
    meas = sp.to_body(world, true)
    seq.gyro = climbanchor.ClimbYaw(0.0)
    seq.gyro.add(math.radians(6.0) / 0.02, 0.02, still=True)
    seq._anchor(np.ones(6, bool), meas)
    assert seq.pose[1] == pytest.approx(true[1], abs=0.003)
    assert seq.pose[2] == pytest.approx(true[2], abs=math.radians(0.3))
    assert seq.pose[3] == pytest.approx(true[3], abs=math.radians(0.1))
    assert np.abs(seq.feet - world).max() < 0.004  # where they are
    assert np.allclose(sp.to_body(seq.feet, seq.pose), sent, atol=1e-9)  # nothing moved
    # a foot on the corner of the edge (30 mm down its face) is left out of the fit
    meas[4] = sp.to_body(world[4:5] - [0.0, 0.0, 0.03], true)[0]
    dz, dp = climbanchor.posture_error(true, world, meas, np.ones(6, bool), seq.edge)
    assert abs(dz) < 0.002 and abs(dp) < math.radians(0.3)
    lower = true - np.array([0.0, 0.02, 0.0, 0.0])
    assert (
        climbanchor.posture_error(true, world, sp.to_body(world, lower), np.ones(6, bool), seq.edge)
        is None
    )


def test_the_gyros_bias_is_the_median_of_its_still_readings():
    """The climb's yaw: the gyro summed less the median of its readings with the body held
    still (0.005 rad/s here, the sim's), not the prior learnt walking (25 % off): slips of a
    leg lifting (brief, fast) and the body's turns do not move it."""
    from ragno.gait import climbanchor

    rng = np.random.default_rng(1)
    g, true, dt = climbanchor.ClimbYaw(0.0037), 0.0, 0.02
    for k in range(5000):  # 100 s: turns of 5 degrees in 1 s every 20 s, slips
        turning = k % 1000 < 50
        rate = math.radians(5.0) if turning else (0.3 if k % 300 < 5 else 0.0)
        true += rate * dt
        g.add(rate + 0.005 + rng.normal(0.0, 0.02), dt, still=not turning)
    assert g.bias() == pytest.approx(0.005, abs=0.0005)
    assert g.yaw() == pytest.approx(true, abs=math.radians(1.0))
    assert abs(climbanchor.ClimbYaw(0.0037).bias() - 0.0037) < 1e-12  # no readings: the prior


@pytest.mark.parametrize("gyro", [False, True])
def test_a_body_turned_more_than_the_plan_has_it_crosses_onto_the_top_on_the_gyro(gyro):
    """The body is turned 10 degrees more (left) than the plan has it, its left front foot
    about to cross to 20 mm past the edge: without the gyro it comes down short of the
    edge, finds no top and goes back; re-anchored on the gyro it lands on the top."""
    from ragno.gait import stepplan as sp
    from ragno.robot.geometry import ROBOT

    r = ROBOT.foot_radius
    seq = _standing_sequence(edge_x=0.20)
    seq.pose = np.array([0.0, ROBOT.body_height, 0.0, 0.0])
    true = seq.pose + np.array([0.0, 0.0, 0.0, math.radians(10.0)])  # it stays there
    world = sp.to_c(neutral_stance(), true)
    world[:, 2] = r
    seq.feet = sp.to_c(sp.to_body(world, true), seq.pose)
    tgt = np.array([0.20 + sp.EDGE_KEEP, seq.feet[0, 1], 0.08 + r])
    seq.queue = [sp.Swing(0, sp.swing_path(seq.feet[0], tgt, seq.edge))]
    meas, contacts = sp.to_body(world, true), np.ones(6, bool)
    rate = math.radians(10.0) / 0.02  # the turn the plan did not see, in the first reading
    for _ in range(3000):
        reading = (rate, 0.02, 0.0) if gyro else None
        feet_b, _, _ = seq.tick(0.02, contacts, meas, gyro=reading)
        rate, meas = 0.0, feet_b  # the servos exact
        fw = sp.to_c(feet_b, true)
        contacts = fw[:, 2] <= seq.edge.ground(fw[:, :2]) + r + 1e-4
        if seq.swing is None:
            break
    assert any("no ground" in e for e in seq.events) != gyro, seq.events
    assert (fw[0, 2] > 0.08) == gyro  # on the top


def test_a_foot_that_cannot_reach_its_known_ground_goes_back_once():
    """A swing aimed at the lower ground comes to its reach without a contact (here the
    ground really is 60 mm lower there: the body, in truth, higher than the plan has it):
    it goes back where it lifted from, once, the plan to be made again; the next time it
    stands where it got to, as before."""
    from ragno.gait import stepplan as sp
    from ragno.robot.geometry import ROBOT

    r = ROBOT.foot_radius
    seq = _standing_sequence(edge_x=0.40)
    seq.pose = np.array([0.0, ROBOT.body_height, 0.0, 0.0])
    seq.feet = sp.to_c(neutral_stance(), seq.pose)
    seq.feet[:, 2] = r
    start = seq.feet[1].copy()
    events = []
    for attempt in range(2):
        tgt = start + np.array([0.04, 0.0, 0.0])
        seq.queue = [sp.Swing(1, sp.swing_path(seq.feet[1], tgt, seq.edge))]
        contacts = np.ones(6, bool)
        for _ in range(3000):
            feet_b, swinging, _ = seq.tick(0.02, contacts, None)
            fc = sp.to_c(feet_b, seq.pose)
            contacts = fc[:, 2] <= r + 1e-4
            contacts[1] &= fc[1, 0] < start[0] + 0.01  # nothing within reach ahead
            if seq.swing is None:
                break
        events += seq.events
        seq.events = []
        if attempt == 0:
            assert any("out of reach" in e and "back where it lifted from" in e for e in events)
            assert np.allclose(seq.feet[1], start, atol=1e-6) and not seq.queue
    assert any("standing on it" in e for e in events), events
