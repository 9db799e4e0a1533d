"""Gait switches while walking, at many instants: continuous feet, stable at every tick, no stop."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from kinsim import KinematicWalk
from test_gait_walk import MIN_FEET, check_walk

from ragno.gait import GaitSettings

GAITS = ("tripod", "ripple", "wave")
INSTANTS = 4  # switch instants spread over one cycle of the gait switched from


@pytest.mark.parametrize("old, new", list(itertools.permutations(GAITS, 2)))
def test_switch_at_many_instants(old, new):
    twist = (0.06, 0.02, 0.0)
    base = KinematicWalk(GaitSettings(gait=old)).run(1.5, [(0.0, {"velocity": twist})])
    period = base.eng.s.period(old)
    worst, longest = np.inf, 0.0
    for j in range(INSTANTS):
        t_switch = 1.5 + j * period / INSTANTS
        base.run(t_switch)
        fork = base.copy()
        after = 1.0 + fork.eng.s.period(new)  # s walked after the switch
        fork.run(t_switch + after, [(t_switch, {"gait": new})])
        rec = fork.record()
        assert rec.gait[-1] == new
        check_walk(rec, min_feet=3)  # continuous, reachable, stable
        worst = min(worst, rec.margin.min())
        # the switch never stops the robot: the body keeps moving forward
        assert np.all(rec.twist[:, 0] > 0.005), f"stopped after a switch at {t_switch:.2f}"
        # the transition ends, then the new pattern's support set holds
        done = np.flatnonzero(~rec.transitioning)
        assert len(done), f"{old}->{new} at {t_switch:.2f} never finished"
        end = rec.t[done[0]] - rec.t[0]
        longest = max(longest, end)
        assert end < 2.0 * fork.eng.s.period(new) + period
        settled = rec.t > rec.t[done[0]] + fork.eng.s.period(new)
        if settled.any():
            assert rec.stance[settled].sum(axis=1).min() >= MIN_FEET[new]
    assert worst > 0.0


def test_switch_during_a_switch_and_back():
    kw = KinematicWalk(GaitSettings(gait="tripod"))
    kw.run(
        7.0,
        [
            (0.0, {"velocity": (0.08, 0.0, 0.1)}),
            (1.5, {"gait": "wave"}),
            (1.8, {"gait": "ripple"}),
            (2.6, {"gait": "tripod"}),
            (4.0, {"gait": "wave", "changes": {"wave_duty": 0.9}}),
            (5.5, {"gait": "tripod"}),
        ],
    )
    rec = kw.record()
    check_walk(rec, min_feet=3)
    assert kw.eng.switches == 5 and rec.gait[-1] == "tripod"


def test_switch_while_turning_and_sideways():
    for twist in [(0.0, 0.0, 0.5), (0.0, -0.06, 0.0)]:
        kw = KinematicWalk(GaitSettings(gait="ripple"))
        kw.run(
            5.0, [(0.0, {"velocity": twist}), (1.7, {"gait": "tripod"}), (3.3, {"gait": "wave"})]
        )
        check_walk(kw.record(), min_feet=3)
