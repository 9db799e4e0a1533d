"""The reflex layer changes the gait strategy on the whole stack: Zenoh, MuJoCo, lockstep, holes."""

from __future__ import annotations

import re

from ragno.services.reflex.main import ReflexSettings
from ragno.services.reflex.monitor import ReflexMonitor

from ragno.msgs import ReflexEvent
from ragno.scenario import load_scenario

# The shipped holes scenario, shortened: the front feet reach the first holes at ~3 s.
HOLES = """\
name: holes-strategy
description: tripod over 8 cm deep holes; reflex events must make the gait cautious
terrain: {kind: holes, size: 0.06, at_x: [0.35, 0.75], at_y: [0.14, -0.14], depth: 0.08}
gait: {type: tripod, step_height: 0.02}
timeline:
  - {t: 0.0, velocity: {vx: 0.06, vy: 0.0, wz: 0.0}}
duration: 7.0
"""


def test_reflex_events_make_the_gait_cautious_over_holes(tmp_path, monkeypatch):
    from ragno.experiment.runner import run_scenario

    path = tmp_path / "holes.yaml"
    path.write_text(HOLES)
    # only reflex/events count: the change has to come through the reflex service
    monkeypatch.setenv("RAGNO_GAIT_STRATEGY_SOURCE", "reflex")
    log_path = tmp_path / "run.log"
    with open(log_path, "w") as log:
        try:
            m = run_scenario(
                load_scenario(path),
                lockstep=True,
                log=log,
                timeout=120,
                extra_services={"reflex": None},
            )
        except RuntimeError:
            log.flush()
            raise AssertionError(log_path.read_text()[-4000:]) from None
    text = log_path.read_text()
    assert "strategy_source='reflex'" in text
    counted = re.findall(r"reflex: leg \d (missed|early)", text)
    assert len(counted) >= 3, text[-3000:]
    assert "strategy more cautious: 3 contact events" in text, text[-3000:]
    # the gait changed (tripod -> ripple) and the walk kept a positive margin, upright
    assert m["gait_switches"] >= 1 and m["final_gait"] in ("ripple", "wave"), m
    assert "strategy level 1: ripple" in text, text[-3000:]
    assert m["min_stability_margin_m"] > 0.0 and not m["fell"], m
    assert m["displacement_m"] > 0.2, m


def test_reflex_monitor_early_only_once_the_swing_is_under_way():
    class Ph:
        def __init__(self, swing, tdi):
            self.swing, self.touchdown_in = swing, tdi

    mon = ReflexMonitor(ReflexSettings(early_margin_s=0.06, early_from=0.15))
    legs = [Ph(False, 0.0)] * 6
    mon.on_phase(legs, 0.0)
    mon.on_contacts([True] * 6, 0.0)
    legs = [Ph(True, 0.35)] + [Ph(False, 0.0)] * 5
    mon.on_phase(legs, 0.0)  # lf lifts: a 0.35 s swing
    mon.on_contacts([False] + [True] * 5, 0.02)
    legs[0] = Ph(True, 0.32)
    mon.on_phase(legs, 0.03)
    assert mon.on_contacts([True] * 6, 0.03) == []  # the foot leaving the ground
    mon.on_contacts([False] + [True] * 5, 0.04)
    legs[0] = Ph(True, 0.2)
    mon.on_phase(legs, 0.15)
    assert mon.on_contacts([True] * 6, 0.15) == []  # hit something mid-swing ...
    ev = mon.on_contacts([True] * 6, 0.17)  # ... and it stays closed
    assert [(leg, kind) for leg, kind, _ in ev] == [(0, ReflexEvent.KIND_EARLY_CONTACT)]
    assert mon.on_contacts([True] * 6, 0.19) == []  # once


def test_reflex_aligner_judges_a_reading_against_the_phase_the_robot_executed():
    """Real time: the gait is 60 ms ahead; its latest phase has lf swinging, but the
    reading belongs to a command whose phase still had lf down: no early contact."""
    from ragno.services.reflex.align import PhaseAligner

    class Ph:
        def __init__(self, swing, tdi):
            self.swing, self.touchdown_in = swing, tdi

    al = PhaseAligner(ReflexMonitor(ReflexSettings()))
    down = [Ph(False, 0.0)] * 6
    for k in range(10):  # 0.00..0.18: all down
        al.on_command(k + 1, 0.02 * k)
        if k == 1:
            al.on_joints([False] * 6, 1, 0.02)  # the robot runs commands
        al.on_phase(down, 0.02 * k)
    for k in range(10, 14):  # 0.20..0.26: lf lifts (0.35 s)
        al.on_command(k + 1, 0.02 * k)
        al.on_phase([Ph(True, 0.35 - 0.02 * (k - 10))] + down[1:], 0.02 * k)
    # the robot has applied command 9 (stamp 0.16) at t=0.18: the foot is still down
    assert al.on_joints([False] * 6, 9, 0.18) == []
    assert al.on_contacts([True] * 6, 0.18) == []
    assert al.on_joints([False] * 6, 10, 0.20) == []  # command 10: stamp 0.18
    assert al.on_contacts([True] * 6, 0.20) == []
    assert al.monitor.swing[0] is False  # the lift is not reached yet
    assert al.on_joints([False] * 6, 13, 0.24) == []  # command 13: stamp 0.24
    assert al.on_contacts([False] + [True] * 5, 0.24) == []  # lifted, under way
    assert al.monitor.swing[0] is True
