"""The bridge's `--clock sim`: a measurement is stamped with the end of its sim period."""

from __future__ import annotations

import pytest
from ragno.services.bridge.simclock import DEFAULT_PERIOD_S, SimClock

from ragno.msgs import Clock


def test_stamps_follow_the_clock_with_its_own_period():
    c = SimClock()
    assert c.now() == 0.0  # before the first clock: sim time starts at 0
    c.on_clock(Clock(sim_time=0.0, tick=1, lockstep=True))
    assert c.now() == pytest.approx(DEFAULT_PERIOD_S)
    c.on_clock(Clock(sim_time=0.01, tick=2, lockstep=True))  # a 10 ms tick
    assert c.period == pytest.approx(0.01) and c.now() == pytest.approx(0.02)
    c.on_clock(Clock(sim_time=0.01, tick=2, lockstep=True))  # a repeated tick: no change
    assert c.now() == pytest.approx(0.02)


def test_a_restarted_sim_restarts_the_stamps():
    c = SimClock()
    c.on_clock(Clock(sim_time=5.0, tick=251))
    c.on_clock(Clock(sim_time=0.0, tick=1))
    assert c.now() == pytest.approx(c.period)
