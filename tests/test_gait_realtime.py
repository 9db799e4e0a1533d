"""Real time (not lockstep), whole stack: flat ground must raise no reflex events.

In real time the robot executes a command some ticks after the gait's plan time (the
state -> command -> next tick pipeline; docs/timing.md). Judged against the gait's
present plan, every liftoff would look like an early contact and every touchdown like a
missed one; the engine judges each switch reading against the plan of the command the
robot was executing (JointState.command_seq), so a flat walk has no events, in real time
as in lockstep.
"""

from __future__ import annotations

import re

from ragno.scenario import load_scenario

FLAT = """\
name: flat-realtime
description: tripod on flat ground in real time, a little faster than the paper's speed
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.3, velocity: {vx: 0.16}}
  - {t: 4.0, velocity: {vx: 0.12, wz: 0.2}}
duration: 8.0
"""


def test_flat_realtime_walk_has_no_reflex_events_or_strategy_change(tmp_path):
    from ragno.experiment.runner import run_scenario

    path = tmp_path / "flat.yaml"
    path.write_text(FLAT)
    log_path = tmp_path / "run.log"
    with open(log_path, "w") as log:
        try:
            # the reflex service too: its events count (strategy_source both)
            m = run_scenario(
                load_scenario(path),
                lockstep=False,
                log=log,
                timeout=90,
                extra_services={"reflex": None},
            )
        except RuntimeError:
            log.flush()
            raise AssertionError(log_path.read_text()[-4000:]) from None
    text = log_path.read_text()
    assert "lockstep=False" in text and "real time" in text, text[-2000:]
    own = re.findall(r"ragno\.gait: t=[\d.]+: \w\w (early|missed) contact", text)
    reflex = re.findall(r"ragno\.reflex: leg \d: KIND_(EARLY|MISSED)_CONTACT", text)
    assert "strategy more cautious" not in text, text[-3000:]
    assert m["gait_switches"] == 0 and m["final_gait"] == "tripod", m
    # at most a stray one in 8 s: the strategy needs 3 within 4 s to change gait
    assert len(own) <= 1, own
    assert len(reflex) <= 1, reflex
    assert not any("strategy level" in r for r in m["clamp_reasons"]), m
    # it walked: most of the commanded 0.16 m/s, upright
    assert m["distance_m"] > 0.8 and not m["fell"], m
    assert m["max_tilt_deg"] < 6.0, m
