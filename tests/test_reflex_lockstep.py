"""The lockstep reflex: its inputs judged in tick order, whatever order they arrive in."""

from __future__ import annotations

import random
from types import SimpleNamespace

import pytest
from ragno.services.gait.commands import REFLEX_HOLD_MAX_S, Commands
from ragno.services.reflex.align import PhaseAligner
from ragno.services.reflex.inputs import LAG_S, judge_tick
from ragno.services.reflex.main import ReflexSettings
from ragno.services.reflex.monitor import ReflexMonitor
from ragno.services.reflex.ticks import KINDS, TickOrder

DT = 0.02


def _walk(n_ticks: int) -> list[tuple[str, float, object]]:
    """The four messages of each tick of a walk in which leg 0 finds no ground after its
    swing (a hole: a missed contact) and leg 1's switch closes mid-swing (an early
    contact), as (kind, stamp, payload)."""
    out = []
    for k in range(n_ticks):
        t = round(k * DT, 6)
        cycle = (k % 50) / 50.0
        swing = cycle < 0.5
        # a tripod, 1 s cycles: legs 0, 2, 4 swing in the first half, 1, 3, 5 in the second
        until = (0.5 - cycle, (1.0 - cycle) % 1.0 or 1.0)
        legs = [
            SimpleNamespace(swing=swing if i % 2 == 0 else not swing, touchdown_in=until[i % 2])
            for i in range(6)
        ]
        contact = [not leg.swing for leg in legs]
        contact[0] = False  # leg 0 never finds ground
        if legs[1].swing and 0.2 < (cycle - 0.5) % 1.0 < 0.3:
            contact[1] = True  # leg 1 meets something mid-swing
        seq = k + 1
        out += [
            ("joints", t, ([False] * 6, k)),  # the command of the tick before was applied
            ("contacts", t, contact),
            ("command", t, seq),
            ("phase", t, legs),
        ]
    return out


def _events(arrivals) -> list:
    align = PhaseAligner(ReflexMonitor(ReflexSettings()))
    order = TickOrder()
    events = []
    for kind, t, payload in arrivals:
        for tt, msgs in order.put(kind, t, payload):
            events += [(round(tt + LAG_S, 6), *e) for e in judge_tick(align, tt, msgs)]
    return events


def test_events_do_not_depend_on_the_arrival_order():
    msgs = _walk(200)
    in_order = _events(msgs)
    kinds = {e[2] for e in in_order}
    assert len(kinds) == 2, in_order  # early and missed contacts both happen
    rng = random.Random(7)
    for _ in range(5):
        # the keys interleaved at random (one key's messages keep their order, as Zenoh
        # delivers them): a tick's messages mixed with the next ticks' ones
        streams = [[m for m in msgs if m[0] == kind] for kind in KINDS]
        shuffled = []
        while any(streams):
            shuffled.append(rng.choice([s for s in streams if s]).pop(0))
        assert shuffled != msgs
        assert _events(shuffled) == in_order


def test_ticks_come_out_whole_and_in_order():
    order = TickOrder()
    assert order.put("joints", 0.02, "j1") == []
    assert order.put("joints", 0.0, "j0") == []
    for kind in ("contacts", "command"):
        assert order.put(kind, 0.0, kind) == []
    out = order.put("phase", 0.0, "p0")
    assert [t for t, _ in out] == [0.0] and set(out[0][1]) == set(KINDS)
    assert order.put("joints", 0.0, "again") == []  # the sim resent the tick
    assert order.dropped == 1 and order.incomplete == 0


def test_a_tick_that_lost_a_message_goes_out_when_that_key_moved_on():
    order = TickOrder()
    for kind in ("joints", "contacts", "command"):  # tick 0's phase is lost
        order.put(kind, 0.0, kind)
    out = []
    for kind in ("joints", "contacts", "command"):
        out += order.put(kind, 0.02, kind)
    assert out == []  # tick 0's phase may still come
    out = order.put("phase", 0.02, "phase")
    assert [t for t, _ in out] == [0.0, 0.02]
    assert "phase" not in out[0][1] and order.incomplete == 1


def test_a_clock_far_back_is_a_new_time_base():
    order = TickOrder()
    for kind in KINDS:
        order.put(kind, 5.0, kind)
    out = []
    for kind in KINDS:
        out += order.put(kind, 0.0, kind)
    assert [t for t, _ in out] == [0.0]


def test_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="unknown input kind 'imu'"):
        TickOrder().put("imu", 0.0, None)


def test_the_gait_holds_a_lockstep_reflex_event_for_its_tick():
    assert Commands._later("reflex", 1.04, 1.0)
    assert not Commands._later("reflex", 1.0, 1.0)
    # stamped far ahead: another clock, counted at once rather than held for ever
    assert not Commands._later("reflex", 1.0 + 2 * REFLEX_HOLD_MAX_S, 1.0)
    assert Commands._later("velocity", 1.0 + 2 * REFLEX_HOLD_MAX_S, 1.0)
