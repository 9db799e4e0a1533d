"""A foot over a hole: it feels back for ground, the walk goes on past, nothing hangs in it."""

from __future__ import annotations

import numpy as np
from kinsim import KinematicWalk

from ragno.gait import guard
from ragno.gait.holes import PROBE_STEP
from ragno.gait.settings import GaitSettings
from ragno.robot.geometry import LEG_NAMES, neutral_stance

HOLE = 0.06  # m square
DEPTH = 0.15  # deeper than a leg reaches, the body lowered for it (ragno.gait.descent)


def _hole_under(leg: str, flat, near_x: float):
    """The ground with a HOLE-square hole where `leg` put its foot down on the flat walk,
    the touchdown nearest near_x (the hole's near edge a third of it before)."""
    i = LEG_NAMES.index(leg)
    down = flat.stance[1:, i] & ~flat.stance[:-1, i]
    xs = flat.feet_world[1:, i, 0][down]
    x_td = float(xs[np.argmin(np.abs(xs - near_x))])
    xa, ya = x_td - HOLE / 3, float(neutral_stance()[i, 1])

    def ground(x: float, y: float) -> float:
        inside = xa <= x <= xa + HOLE and abs(y - ya) <= HOLE / 2
        return -DEPTH if inside else 0.0

    return ground, xa


def test_a_foot_over_a_hole_feels_back_for_ground_and_the_walk_goes_on():
    gait = "wave"  # the longest stance: a search that ends in the hole, then the probes
    timeline = [(0.0, {"velocity": (0.04, 0.0, 0.0)})]
    flat = KinematicWalk(GaitSettings(gait=gait)).run(10.0, timeline).record()
    ground, xa = _hole_under("lf", flat, 0.2)
    rec = KinematicWalk(GaitSettings(gait=gait), ground=ground).run(10.0, timeline).record()
    events = [e for tk in rec.ticks for e in tk.events]
    assert any(e.startswith("lf missed contact") for e in events), events
    # it reaches down for the ground (`ragno.gait.descent`), the body waiting; a search
    # that ends at the leg's reach feels back for the ground within three probes
    assert any(e.startswith("lf: no ground within 25 mm: reaching down") for e in events)
    if any(e.startswith("lf: no ground within its reach") for e in events):
        found = [e for e in events if e.startswith("lf found ground")]
        assert found and int(found[0].split()[3]) <= 3000 * PROBE_STEP, events
    # the walk went on past the hole (the body waits while a foot probes: slower)
    assert rec.feet_world[-1, 0, 0] > xa + HOLE, rec.feet_world[-1, 0]
    # a foot put down short waits (the body with it) for its turn to lift: slower, on
    assert rec.pose[-1, 0] > 0.6 * flat.pose[-1, 0], (rec.pose[-1], flat.pose[-1])
    # no stance foot is left hanging below the ground (in the hole) once it has probed
    after = rec.t > rec.t[-1] - 3.0
    feet = rec.feet_world[after]
    depth = feet[..., 2] - np.vectorize(ground)(feet[..., 0], feet[..., 1])
    # (20 mm: the perfect robot reads the feet's terrain offsets as heights, and the walk
    # plane a foot reaching down sets pitches them by a few mm; a foot in the hole: 0.15 m)
    assert np.all(depth[rec.stance[after]] > -0.02), depth.min()
    assert rec.margin.min() > 0.0


def test_a_probe_waits_until_the_other_feet_hold_the_body():
    # a foot that found no ground bears nothing: it may lift to probe only once the
    # other feet on the ground hold the body by the lift margin without it
    walk = KinematicWalk(GaitSettings(gait="wave")).run(1.0, [(0.0, {"velocity": (0.0, 0, 0)})])
    eng = walk.eng
    lf = LEG_NAMES.index("lf")
    com_l, rot_lb = eng._com_level(), eng.level.rot_lb
    eng.terrain.exhausted[lf] = True
    # lf hangs; of the rest only lr, rm and rr are down: the CoM near that support's edge
    eng.sched.swing[:] = [False, True, False, True, True, False]
    others = ~eng.sched.swing & (np.arange(6) != lf)
    assert guard.margin(eng.feet, others, com_l, rot_lb) < eng.s.lift_margin
    assert eng._probe_holes(0.0, com_l, rot_lb) == []
    assert eng.terrain.exhausted[lf] and lf not in eng.over
    # the others down again: it probes
    eng.sched.swing[:] = False
    events = eng._probe_holes(0.02, com_l, rot_lb)
    assert events and events[0].startswith("lf: no ground within"), events
    assert lf in eng.over and not eng.terrain.exhausted[lf]
