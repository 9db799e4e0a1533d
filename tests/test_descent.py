"""A foot finding no ground reaches down for it, the body lowering; a drop too deep is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ragno.gait import GaitEngine, GaitSettings
from ragno.gait.descent import (
    BEAR_DEPTH,
    DROP_TOL,
    DROP_WALKABLE,
    UNDER_CLEAR,
    VOID_CLEAR,
    VOID_NEAR,
    VOID_RANGE,
    Voids,
    _lowering,
    underside_clear,
)
from ragno.gait.footing import stance_at
from ragno.gait.tick import Sensors
from ragno.robot import kinematics, reach
from ragno.robot.geometry import LEG_NAMES, ROBOT

LF = LEG_NAMES.index("lf")


def _standing():
    return stance_at(ROBOT.body_height)


def test_the_underside_over_flat_ground_lowers_with_the_body_and_its_nose():
    feet = _standing()
    dz, pitch = np.array([0.0, -0.02, 0.0]), np.array([0.0, 0.0, math.radians(10)])
    got = underside_clear(feet, np.ones(6, bool), dz, pitch, np.eye(3))
    sx, _, sz = ROBOT.body_size
    standing = ROBOT.body_height - sz / 2
    # pitched nose down, the front corners of the underside come down first
    want = [standing, standing - 0.02, standing - sx / 2 * math.sin(math.radians(10))]
    assert got == pytest.approx(want, abs=5e-4)


def test_the_ground_of_a_higher_foot_ends_at_a_lower_one():
    # front and middle feet on ground 80 mm down: the top the rear feet stand on need not
    # reach under the body's front past them, so a nose-down pitch keeps more room there
    # than it would if the top went on
    feet = _standing()
    low = feet.copy()
    low[[0, 1, 3, 4], 2] -= 0.08
    pitch = np.array([math.radians(14)])
    dz = np.array([-0.01])
    on_top = underside_clear(feet, np.ones(6, bool), dz, pitch, np.eye(3))[0]
    stepped = underside_clear(low, np.ones(6, bool), dz, pitch, np.eye(3))[0]
    assert stepped > on_top + 0.01, (stepped, on_top)


@pytest.mark.parametrize("drop", [0.05, 0.06, 0.07])
def test_a_front_foot_reaches_lower_ground_with_the_body_lowered_and_pitched(drop):
    feet, stance = _standing(), np.ones(6, bool)
    point = feet[LF].copy()
    point[2] -= drop
    ground = stance.copy()
    ground[LF] = False
    assert not kinematics.joints_from_feet_body(
        np.where(np.arange(6)[:, None] == LF, point, feet), raise_on_error=False
    )[1][LF]
    mv = _lowering(feet, stance, LF, point, ground, np.eye(3))
    assert mv is not None
    dz, dpitch = mv
    assert dz < 0.0 and dpitch >= 0.0  # down, and if pitched then nose down
    # checked again from scratch: after the move every foot is in reach, the body clear
    moved = reach.moved_points(feet, dz, dpitch)[0]
    moved[LF] = reach.moved_points(point[None], dz, dpitch)[0, 0]
    assert kinematics.joints_from_feet_body(moved, raise_on_error=False)[1].all()
    clear = underside_clear(feet, ground, np.array([dz]), np.array([dpitch]), np.eye(3))[0]
    assert clear >= UNDER_CLEAR


def test_no_body_move_reaches_a_drop_of_a_tenth_of_a_metre():
    feet, stance = _standing(), np.ones(6, bool)
    point = feet[LF].copy()
    point[2] -= 0.10
    ground = stance.copy()
    ground[LF] = False
    assert _lowering(feet, stance, LF, point, ground, np.eye(3)) is None


def test_voids_a_second_miss_near_the_first_is_a_drop_and_they_move_with_the_body():
    v = Voids()
    assert not v.add((0.2, 0.1))
    assert not v.add((0.2, -0.1))  # the other side: another place
    assert len(v.drops()) == 0
    assert v.add((0.2 + 0.5 * VOID_NEAR, 0.1))
    assert len(v.drops()) == 1 and len(v.pts) == 2
    v.carry(np.array([0.1, 0.0, 0.0]), 1.0)  # the body 0.1 m on: the places 0.1 m back
    assert v.drops()[0] == pytest.approx([0.2 + 0.5 * VOID_NEAR - 0.1, 0.1])
    v.carry(np.array([-1.0, 0.0, 0.0]), 1.0)
    assert len(v.pts) == 0  # beyond VOID_RANGE: forgotten
    assert VOID_RANGE < 1.0


def _walking_wave() -> GaitEngine:
    """A wave walk on flat ground, every stance foot's switch closed, its legs stopped
    on the ground (none in the air, none due to lift)."""
    eng = GaitEngine(GaitSettings(gait="wave"))
    eng.reset()
    eng.set_velocity(0.04, 0.0, 0.0)
    for k in range(200):
        eng.step(0.02 * k, Sensors(contacts=~eng.sched.swing))
    eng.sched.swing[:] = False
    eng.sched.next_lift[:] = math.inf
    return eng


@pytest.mark.parametrize("felt", [0.006, 0.03])
def test_a_foot_still_feeling_for_its_ground_bears_nothing_so_its_neighbour_keeps_down(felt):
    # lf came down where its ground was expected, found none and has felt `felt` lower: a
    # foot in the air holds nothing up. rf lifting would leave the body on the middle and
    # rear feet, its centre of mass ahead of the middle ones: it waits for lf's contact.
    assert felt > BEAR_DEPTH
    eng = _walking_wave()
    rf = LEG_NAMES.index("rf")
    eng.terrain.landed(LF, eng.terrain.dz[LF], early=False, contact=False)
    eng.terrain.dz[LF] -= felt
    eng.feet[LF, 2] -= felt
    assert not eng._bearing()[LF]
    eng.sched.next_lift[rf] = eng.sched.phi
    com_l, rot_lb = eng._com_level(), eng.level.rot_lb
    assert eng._liftoffs(20.0, False, np.zeros(6, bool), com_l, rot_lb, False) == []
    assert not eng.sched.swing[rf]
    # its switch closes: it bears, and rf lifts
    eng.terrain.update(0.02, eng.feet, ~eng.sched.swing, np.ones(6, bool), None, 2.0, 0.2)
    assert eng._bearing()[LF]
    eng._liftoffs(20.02, False, np.zeros(6, bool), com_l, rot_lb, False)
    assert eng.sched.swing[rf]


@pytest.mark.parametrize("felt", [0.0, 0.002])
def test_a_touchdown_read_before_its_contact_still_bears(felt):
    # on flat ground a foot is often down a tick or a few before its switch closes: it
    # stands on its ground, so the walk does not wait for the switch (a walk backwards
    # lost a third of its distance so)
    assert felt <= BEAR_DEPTH
    eng = _walking_wave()
    eng.terrain.landed(LF, eng.terrain.dz[LF], early=False, contact=False)
    eng.terrain.dz[LF] -= felt
    eng.feet[LF, 2] -= felt
    assert eng.terrain.searching[LF] and eng._bearing()[LF]


def _engine_with_drop(xy) -> GaitEngine:
    eng = GaitEngine(GaitSettings(gait="wave"))
    eng.reset()
    eng.voids.add(xy)
    eng.voids.add(xy)
    return eng


def test_a_walk_towards_a_refused_drop_stands_and_one_away_from_it_walks():
    n = stance_at(ROBOT.body_height)[LF]
    eng = _engine_with_drop((n[0] + 2 * VOID_CLEAR, n[1]))  # just ahead of lf's place
    ahead = eng._refuse_drops(np.array([0.04, 0.0, 0.0]))
    assert ahead[0] <= 1e-9 and "refused" in eng._refused and "lf" in eng._refused
    back = eng._refuse_drops(np.array([-0.04, 0.0, 0.0]))
    assert back[0] == pytest.approx(-0.04) and eng._refused == ""
    right = eng._refuse_drops(np.array([0.0, -0.04, 0.0]))  # away from the left side
    assert right[1] == pytest.approx(-0.04)


def test_a_drop_under_a_foots_place_backs_the_body_off_it():
    n = stance_at(ROBOT.body_height)[LF]
    eng = _engine_with_drop((n[0] + 0.5 * VOID_CLEAR, n[1]))
    got = eng._refuse_drops(np.array([0.0, 0.0, 0.0]))
    assert got[0] < 0.0 and got[1] < 0.0  # away from the place ahead on the left
    assert "backing off" in eng._refused


@pytest.mark.slow
def test_the_deepest_walkable_drop_is_the_kinematics():
    """DROP_WALKABLE against the reach model: the front legs reaching down from over the
    top, and the rear legs leaving a top, the body's underside UNDER_CLEAR above it."""
    sx, _, sz = ROBOT.body_size
    front, rear = 0.0, 0.0
    for h in np.arange(0.04, 0.121, 0.0025):
        for p in np.radians(np.arange(-20, 21, 1)):
            d = -reach.deepest_step(h, p, reach.FRONT)
            if not math.isnan(d) and reach.body_clearance(h, p) >= UNDER_CLEAR:
                front = max(front, d)
            up = reach.highest_step(h, p, reach.REAR)
            corner = h + (np.array([-sx / 2, 0.0, -sz / 2]) @ reach._rot(p).T)[2]
            if not math.isnan(up) and corner - up >= UNDER_CLEAR:
                rear = max(rear, up)
    assert min(front, rear) == pytest.approx(DROP_WALKABLE, abs=0.003), (front, rear)
    assert DROP_WALKABLE + DROP_TOL < 0.10  # a tenth of a metre is refused


def test_a_front_leg_stepping_off_a_top_does_not_take_its_tibia_for_an_edge_ahead():
    eng = GaitEngine(GaitSettings(gait="wave", climb=True))
    eng.reset()
    eng.sched.swing[:] = False
    eng.sched.swing[LF] = True
    eng._lag[:] = 0.0
    eng._lag[LF] = 0.05  # the measured foot held 50 mm off its command mid-swing
    eng.lift_from[LF] = eng.feet[LF]
    eng.lift_from[LF, 2] = eng.ground_z()  # lifted from the ground the others stand on
    assert eng._obstructed(LF, landing=False)  # an edge ahead: the climb's cue
    eng.lift_from[LF, 2] = eng.ground_z() - 0.05  # lifted from 50 mm below them: a far edge
    assert not eng._obstructed(LF, landing=False)


@pytest.mark.slow
def test_the_stack_walks_down_a_0075_step_in_lockstep(tmp_path):
    """`ragno run --lockstep` down a 0.075 m step 0.30 m ahead at 0.05 m/s (not a case of
    scenarios/: another height, edge and speed): no fall, the margin above 0 on every
    tick, the body never on the edge, and the whole robot below it at the end."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    sc = tmp_path / "down-075.yaml"
    sc.write_text(
        "name: down-075\ndescription: wave down a 0.075 m step\n"
        "terrain: {kind: steps, height: -0.075, at_x: 0.30}\ngait: {type: wave}\n"
        "timeline:\n  - {t: 0.0, velocity: {vx: 0.05, vy: 0.0, wz: 0.0}}\nduration: 35.0\n"
    )
    ragno = str(Path(sys.executable).with_name("ragno"))
    r = subprocess.run(
        [ragno, "run", str(sc), "--lockstep", "--json"],
        capture_output=True,
        text=True,
        timeout=1800,
        cwd=Path(__file__).resolve().parent.parent,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    m = json.loads(r.stdout)
    assert not m["fell"]
    assert m["min_stability_margin_m"] > 0.0
    assert m["min_body_clearance_m"] > 0.0
    assert m["final_pose"]["x"] >= 0.30 + 0.20  # the rear feet past the edge: all below
