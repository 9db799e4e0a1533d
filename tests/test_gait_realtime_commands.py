"""Real time, whole stack: a gait whose velocity command changes every tick keeps its period.

Each new command costs the stride limiter a cycle's evaluation (nothing of it cached); if
that made a tick run past its period, the robot's next state would get no command of its
own, which the gait counts (`robot_ticks_skipped`, in its exit log). The planner's worst
case: a new speed and turn rate every 20 ms, some of them beyond what the tripod can walk.
"""

from __future__ import annotations

import re

from ragno.scenario import load_scenario

TICKS = 200  # 4 s of commands, one per control period
SKIP_FRACTION = 0.02  # of the robot's ticks, for a preempted process on a shared host


def _scenario() -> str:
    lines = [
        "name: commands-every-tick",
        "description: tripod in real time, a new velocity command every control period",
        "terrain: {kind: flat}",
        "gait: {type: tripod}",
        "timeline:",
    ]
    for k in range(TICKS):
        # on the gait's real-time velocity grid (5 mm/s, 0.02 rad/s), every one new
        vx = 0.04 + 0.005 * (k % 37)
        wz = -0.3 + 0.02 * ((7 * k) % 31)
        lines.append(f"  - {{t: {0.3 + 0.02 * k:.2f}, velocity: {{vx: {vx:.3f}, wz: {wz:.2f}}}}}")
    lines.append(f"duration: {0.3 + 0.02 * TICKS + 0.5:.1f}")
    return "\n".join(lines) + "\n"


def test_realtime_gait_keeps_its_period_with_a_new_command_every_tick(tmp_path):
    from ragno.experiment.runner import run_scenario

    path = tmp_path / "commands.yaml"
    path.write_text(_scenario())
    log_path = tmp_path / "run.log"
    with open(log_path, "w") as log:
        try:
            m = run_scenario(load_scenario(path), lockstep=False, log=log, timeout=120)
        except RuntimeError:
            log.flush()
            raise AssertionError(log_path.read_text()[-4000:]) from None
    text = log_path.read_text()
    got = re.search(r"gait: stopped after (\d+) ticks \(\d+ gait switches, (\d+) robot ticks", text)
    assert got, text[-3000:]
    ticks, skipped = int(got.group(1)), int(got.group(2))
    # the gait answered (nearly) every robot tick while its command changed every tick
    assert skipped <= max(2, SKIP_FRACTION * ticks), (skipped, ticks, m["ticks"])
    assert ticks >= 0.9 * m["ticks"], (ticks, skipped, m["ticks"])
    # and it walked, following the commands
    assert m["distance_m"] > 0.2 and not m["fell"], m
