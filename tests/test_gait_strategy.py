"""The gait strategy on reflex events: the policy, the contact watch, the engine switching on it."""

from __future__ import annotations

import numpy as np
import pytest
from kinsim import KinematicWalk
from test_gait_walk import check_walk

from ragno.config import ConfigError
from ragno.gait import GaitSettings
from ragno.gait.strategy import (
    BODY,
    BODY_MOTION,
    EARLY,
    INCLINE,
    MISSED,
    ContactWatch,
    GroundWatch,
    StrategyPolicy,
)


def policy(**kw) -> StrategyPolicy:
    return StrategyPolicy(GaitSettings().updated(kw))


def test_repeated_events_in_the_window_raise_the_level_once():
    p = policy(strategy_events=3, strategy_window=2.0)
    assert p.observe(0.0, 0, MISSED) and p.observe(0.5, 1, EARLY)
    assert p.update(0.5, 0.02, 0.7, True) is None and p.level == 0
    # the first event has left the window when the third comes: still level 0
    assert p.observe(2.4, 2, MISSED)
    assert p.update(2.4, 0.02, 0.7, True) is None and p.level == 0
    assert p.observe(2.45, 3, EARLY)
    why = p.update(2.45, 0.02, 0.7, True)
    assert p.level == 1 and why.startswith("more cautious: 3 contact events")
    assert "lm early" in why and "lr missed" in why and "rf early" in why
    # the events that raised it do not raise it again
    assert p.update(2.47, 0.02, 0.7, True) is None and p.level == 1


def test_one_contact_seen_twice_counts_once():
    p = policy(strategy_events=2)
    assert p.observe(1.0, 4, MISSED)
    assert not p.observe(1.08, 4, MISSED)  # the reflex service's copy of it
    assert p.observe(1.08, 4, EARLY)  # another kind is another event
    assert p.observe(1.5, 4, MISSED)  # the next step's
    with pytest.raises(ValueError, match="kind"):
        p.observe(2.0, 0, "stumble")
    with pytest.raises(ValueError, match="leg"):
        p.observe(2.0, 6, EARLY)


def test_levels_cap_and_come_back_after_clean_cycles():
    p = policy(strategy_events=2, strategy_clean_cycles=2.0, strategy_max_level=2)
    for k, t in enumerate((0.0, 1.0, 2.0)):
        p.observe(t, k, MISSED)
        p.observe(t + 0.01, k, EARLY)
        p.update(t + 0.01, 0.02, 1.0, True)
    assert p.level == 2 and p.changes == 2  # capped at strategy_max_level
    t = 2.01
    while p.level == 2:
        t += 0.02
        p.update(t, 0.02, 1.0, True)
    assert t == pytest.approx(4.0, abs=0.03)  # two cycles of 1 s
    for _ in range(500):  # standing still counts nothing
        p.update(t, 0.02, 1.0, False)
    assert p.level == 1
    p.observe(t + 0.5, 0, EARLY)  # one event: not enough to raise it,
    for _ in range(90):  # but it resets the clean count
        t += 0.02
        p.update(t, 0.02, 1.0, True)
    assert p.level == 1
    for _ in range(20):
        t += 0.02
        p.update(t, 0.02, 1.0, True)
    assert p.level == 0 and p.reason == ""


def test_the_ladder_and_switching_it_off():
    p = policy(strategy_events=1, strategy_step_gain=0.01, strategy_speed_scale=0.5)
    st = p.strategy("tripod", 0.02)
    assert (st.level, st.gait, st.step_height, st.speed_scale, st.stretch) == (
        0,
        "tripod",
        0.02,
        1.0,
        1.0,
    )
    p.observe(0.0, 0, MISSED)
    p.update(0.0, 0.02, 0.7, True)
    st = p.strategy("tripod", 0.02)
    assert (st.gait, st.speed_scale) == ("ripple", 0.5)
    assert st.step_height == pytest.approx(0.03) and st.stretch == pytest.approx(1.5)
    assert "ripple" in st.describe() and "contact events" in st.describe()
    assert p.strategy("ripple", 0.02).gait == "wave"
    assert p.strategy("wave", 0.045).gait == "wave"
    assert p.strategy("wave", 0.045).step_height == 0.05  # the setting's maximum
    p.s = p.s.updated({"strategy": False})
    assert p.update(0.1, 0.02, 0.7, True).startswith("less cautious: strategy switched off")
    assert p.level == 0 and not p.observe(0.2, 1, EARLY)


def test_parameters_are_typed_and_range_checked():
    with pytest.raises(ConfigError, match="strategy_events"):
        GaitSettings().updated({"strategy_events": 0})
    with pytest.raises(ConfigError, match="strategy_events"):
        GaitSettings().updated({"strategy_events": 2.5})
    with pytest.raises(ConfigError, match="strategy_source"):
        GaitSettings().updated({"strategy_source": "planner"})
    with pytest.raises(ConfigError, match="strategy_speed_scale"):
        GaitSettings().updated({"strategy_speed_scale": 1.5})
    with pytest.raises(ConfigError, match="unknown key 'strategy_gain'"):
        GaitSettings().updated({"strategy_gain": 0.01})


def test_contact_watch_reports_like_the_reflex_service():
    w = ContactWatch(early_margin_s=0.06, missed_grace_s=0.08, early_from=0.15)
    U = np.full(6, 0.5)
    swing = np.array([True, False, False, False, False, False])
    tdi = np.array([0.2, 0, 0, 0, 0, 0])
    down = np.array([False, True, True, True, True, True])
    assert w.update(0.0, swing, U, tdi, down) == []
    # lf hits something: reported once the next reading still has it closed
    assert w.update(0.02, swing, U, tdi, down | [True, 0, 0, 0, 0, 0]) == []
    ev = w.update(0.04, swing, U, tdi, down | [True, 0, 0, 0, 0, 0])
    assert [(e[0], e[1]) for e in ev] == [(0, EARLY)]
    assert w.update(0.06, swing, U, tdi, down | [True, 0, 0, 0, 0, 0]) == []  # once
    # a switch that bounces (closed for one reading) is no contact
    w.update(0.07, swing, U, tdi, down)
    assert w.update(0.08, swing, U, tdi, down | [True, 0, 0, 0, 0, 0]) == []
    assert w.update(0.10, swing, U, tdi, down) == []
    assert w.update(0.12, swing, U, tdi, down) == []
    # a switch closing again as the foot leaves the ground (swing not under way): none
    w.update(0.05, swing, U, tdi, down)
    assert w.update(0.06, swing, np.full(6, 0.05), tdi, down | [True, 0, 0, 0, 0, 0]) == []
    # a landing close to the planned touchdown is no event
    w.update(0.06, swing, U, tdi, down)
    assert w.update(0.08, swing, U, np.full(6, 0.03), down | [True, 0, 0, 0, 0, 0]) == []
    # rm put down on nothing: missed after the grace time, once
    w2 = ContactWatch()
    U = np.zeros(6)
    sw = np.array([False, False, False, False, True, False])
    w2.update(0.0, sw, U, np.zeros(6), ~sw)
    open_rm = np.array([True, True, True, True, False, True])
    assert w2.update(0.02, np.zeros(6, bool), U, np.zeros(6), open_rm) == []
    assert w2.update(0.08, np.zeros(6, bool), U, np.zeros(6), open_rm) == []
    ev = w2.update(0.12, np.zeros(6, bool), U, np.zeros(6), open_rm)
    assert [(e[0], e[1]) for e in ev] == [(4, MISSED)]
    assert w2.update(0.3, np.zeros(6, bool), U, np.zeros(6), open_rm) == []
    assert w2.update(0.3, np.zeros(6, bool), U, np.zeros(6), None) == []  # no switches


def _walk_with_events(settings: GaitSettings, until: float = 12.0) -> KinematicWalk:
    kw = KinematicWalk(settings).run(2.0, [(0.0, {"velocity": (0.12, 0.0, 0.0)})])
    for k, leg in enumerate((0, 4, 2)):  # three holes found in a row
        kw.eng.observe_reflex(kw.k * kw.dt, leg, MISSED)
        kw.run(2.0 + 0.1 * (k + 1))
    return kw.run(until)


def test_engine_drops_to_a_stabler_gait_and_back_with_a_positive_margin():
    kw = _walk_with_events(GaitSettings(strategy_speed_scale=0.7))
    rec = kw.record()
    check_walk(rec, 3)
    gaits = rec.gait
    first = gaits.index("ripple")
    assert 2.0 < rec.t[first] < 2.5  # switched at the third event
    back = len(gaits) - 1 - gaits[::-1].index("ripple") + 1
    assert gaits[back:] and set(gaits[back:]) == {"tripod"}  # back to the command
    assert rec.stance[first:back].sum(axis=1).min() >= 3
    strat = [tk.strategy for tk in rec.ticks]
    assert any("strategy level 1: ripple" in r for r in rec.reasons)
    assert strat[first].startswith("strategy level 1") and strat[-1] == ""
    # slower while cautious: speed x0.7, and no faster than ripple's top speed
    mid = (rec.t > rec.t[first] + 2.0) & (rec.t < rec.t[back] - 0.5)
    assert rec.twist[mid, 0].max() <= 0.7 * 0.12 + 1e-9
    assert rec.twist[-1, 0] == pytest.approx(0.12)
    assert kw.eng.policy.changes == 2 and kw.eng.switches == 2
    events = [e for tk in rec.ticks for e in tk.events if e.startswith("strategy")]
    assert events[0].startswith("strategy more cautious") and "clean cycles" in events[1]


def test_engine_ignores_events_with_the_strategy_off_or_other_source():
    for changes in ({"strategy": False}, {"strategy_source": "contacts"}):
        kw = _walk_with_events(GaitSettings().updated(changes), until=4.0)
        assert set(kw.record().gait) == {"tripod"} and kw.eng.policy.level == 0


# ------------------------------------------------------------------------ gait auto
def test_auto_climbs_the_ladder_to_wave_on_body_events_and_comes_back():
    p = policy(gait="auto", strategy=False, strategy_events=3, strategy_clean_cycles=2.0)
    assert p.strategy("auto", 0.015).gait == "tripod"  # level 0 of auto: tripod
    for k, t in enumerate((0.0, 0.4, 0.8)):
        assert p.observe(t, BODY, BODY_MOTION), k  # counted with the strategy off
    why = p.update(0.8, 0.02, 0.7, True)
    assert p.level == 1 and "3 ground events" in why and "body body-motion" in why
    for t in (1.2, 1.6, 2.0):
        p.observe(t, BODY, INCLINE)
    p.update(2.0, 0.02, 0.7, True)
    assert p.level == 2 and p.strategy("auto", 0.015).gait == "wave"
    for t in (2.4, 2.8, 3.2):  # no level beyond wave
        p.observe(t, 0, MISSED)
    assert p.update(3.2, 0.02, 0.7, True) is None and p.level == 2
    t = 3.2
    while p.level and t < 30:  # smooth ground again: clean cycles bring it back
        t += 0.02
        p.update(t, 0.02, 0.7, True)
    assert p.level == 0 and p.strategy("auto", 0.015).gait == "tripod"
    # a commanded gait caps at strategy_max_level, and its body events are refused
    q = policy(strategy_max_level=1)
    with pytest.raises(ValueError, match="leg -1"):
        q.observe(0.0, BODY, EARLY)
    assert q.max_level == 1 and p.max_level == 2


def test_ground_watch_rocking_and_incline():
    gw = GroundWatch()
    level = np.radians(12.0)
    for _ in range(100):  # a steady tilt is no rocking, a moderate slope no incline
        assert gw.update(0.02, (0.02, -0.03), np.radians(10.0), level) == []
    # a jolt of the reading for two ticks (a wave's liftoff on flat ground) is no rocking
    for _ in range(2):
        assert gw.update(0.02, (0.02 + np.radians(2.0), -0.03), np.radians(10.0), level) == []
    for _ in range(25):
        assert gw.update(0.02, (0.02, -0.03), np.radians(10.0), level) == []
    # the body turned by its footholds, for a tenth of a second and more, is
    ev = []
    for _ in range(10):
        ev += gw.update(0.02, (0.02 + np.radians(2.0), -0.03), np.radians(10.0), level)
    assert ev and {k for k, _ in ev} == {BODY_MOTION}
    assert ev[0][1].startswith("body rocks 1.")
    ev = gw.update(0.02, None, np.radians(14.0), level)
    assert [k for k, _ in ev] == [INCLINE] and "14.0 deg > 12" in ev[0][1]


def test_auto_in_settings_scenarios_and_gait_params():
    from ragno.gait.engine import GaitEngine
    from ragno.gait.settings import changes_from_scenario
    from ragno.scenario import parse_scenario

    eng = GaitEngine(GaitSettings(gait="auto"))
    assert eng.sched.pattern.name == "tripod" and eng.strat.gait == "tripod"
    eng.command(gait="wave")
    eng.step(0.0)
    assert eng.sched.pattern.name == "wave"
    eng.command(gait="auto")
    eng.step(0.02)
    assert eng.strat.gait == "tripod"
    with pytest.raises(ConfigError, match="cycle_period with gait auto"):
        changes_from_scenario({"cycle_period": 1.0}, "auto")
    sc = parse_scenario(
        "name: a\nterrain: {kind: flat}\ngait: {type: auto, step_height: 0.02}\nduration: 1\n"
    )
    assert sc.gait.type == "auto"
    with pytest.raises(ConfigError, match="gait"):
        GaitSettings().updated({"gait": "gallop"}, source="test")


def test_auto_walks_tripod_on_flat_ground_with_no_events():
    kw = KinematicWalk(GaitSettings(gait="auto"))
    kw.step({"velocity": (0.12, 0.0, 0.0)})
    for _ in range(300):
        kw.step(None)
    rec = kw.record()
    assert set(rec.gait) == {"tripod"} and kw.eng.policy.level == 0
