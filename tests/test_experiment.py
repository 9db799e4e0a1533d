"""`ragno run`: scenarios on the whole stack in lockstep (sim + gait over Zenoh), metrics."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ragno.scenario import Terrain, ground_level

REPO = Path(__file__).resolve().parent.parent
RAGNO = str(Path(sys.executable).with_name("ragno"))
KEYS = {
    "distance_m",
    "mean_speed_mps",
    "steady_speed_mps",
    "final_pose",
    "max_tilt_deg",
    "min_stability_margin_m",
    "fell",
    "gait_switches",
    "rtf",
}

SHORT = """\
name: short-switch
description: a short lockstep walk with a gait switch (the end-to-end test)
terrain: {kind: flat}
gait: {type: tripod, step_height: 0.015}
timeline:
  - {t: 0.2, velocity: {vx: 0.12}}
  - {t: 1.6, gait: {type: ripple}}
duration: 3.0
"""


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [RAGNO, "run", *args], capture_output=True, text=True, timeout=timeout, cwd=REPO
    )


@pytest.fixture(scope="module")
def short_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("scen") / "short.yaml"
    p.write_text(SHORT)
    return p


BUSY_LOOPS = 2  # one per core of the 2-core machines: the second run shares its CPU


@pytest.mark.slow
def test_a_lockstep_run_under_load_repeats_a_quiet_one_to_the_bit(short_file, tmp_path):
    """The same run twice, the second beside busy processes that take the cores from the
    stack's: lockstep makes nothing depend on when a message arrives (docs/lockstep.md), so
    the figures are the same to the bit, and no wait ran out."""
    runs, logs = [], []
    for k in range(2):
        logs.append(tmp_path / f"run{k}.log")
        busy = [_busy_loop() for _ in range(BUSY_LOOPS if k else 0)]
        try:
            r = _run(str(short_file), "--lockstep", "--json", "--log", str(logs[-1]))
        finally:
            for p in busy:
                p.kill()
                p.wait()
        assert r.returncode == 0, r.stderr[-3000:]
        runs.append(json.loads(r.stdout))
    m = runs[0]
    assert KEYS <= set(m)
    assert not m["fell"] and m["gait_switches"] == 1 and m["final_gait"] == "ripple"
    assert m["min_stability_margin_m"] > 0.005
    assert 0.2 < m["distance_m"] < 0.45 and m["final_pose"]["x"] > 0.2
    assert abs(m["final_pose"]["y"]) < 0.05 * m["distance_m"]  # drift under 5 %
    assert m["max_tilt_deg"] < 5 and m["rtf"] > 0
    assert m["supply_current_a"] > 1.0
    trouble = [_lockstep_trouble(p) for p in logs]
    quiet, loaded = ({k: v for k, v in x.items() if k != "rtf"} for x in runs)
    assert loaded == quiet, trouble
    for log in logs:
        text = log.read_text()
        assert " 0 lockstep timeouts" in text and "did not arrive" not in text, trouble
        assert "answering on older state" not in text, trouble
        # lockstep links the services directly (peers), not through the router
        assert "gait up: robot=" in text and "sim up: robot=" in text
        assert " mode=client " not in text and text.count(" mode=peer ") >= 2, text[-2000:]


def _busy_loop() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def _lockstep_trouble(log: Path) -> list[str]:
    words = ("lockstep", "stale", "did not arrive", "timeout", "rejected", "WARNING")
    return [line for line in log.read_text().splitlines() if any(w in line for w in words)]


@pytest.mark.slow
def test_shipped_tripod_walk_reaches_the_papers_speed():
    r = _run("scenarios/walk-tripod.yaml", "--lockstep", "--json")
    assert r.returncode == 0, r.stderr[-3000:]
    m = json.loads(r.stdout)
    assert m["steady_speed_mps"] >= 0.16 and not m["fell"]
    assert m["min_stability_margin_m"] > 0.01
    # progress on stderr while it ran (stdout is the JSON alone), from the start to the end
    ticks = re.findall(r"sim\s+([.\d]+) / (\d+) s\s+\(wall", r.stderr)
    assert ticks and float(ticks[0][0]) < 1.0, r.stderr[-2000:]
    assert float(ticks[-1][0]) >= float(ticks[-1][1]) - 10.0, r.stderr[-2000:]


def test_bad_scenarios_exit_nonzero_naming_the_problem(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nduration: 2\ntimeline:\n  - {t: 0.5, velocity: {vz: 1}}\n")
    r = _run(str(bad), "--json")
    assert r.returncode == 2 and "bad.yaml:4" in r.stderr and "vz" in r.stderr
    duty = tmp_path / "duty.yaml"
    duty.write_text("name: duty\nduration: 2\ngait: {type: tripod, duty_factor: 0.3}\n")
    r = _run(str(duty))
    assert r.returncode == 2 and "tripod_duty" in r.stderr
    r = _run(str(tmp_path / "missing.yaml"))
    assert r.returncode == 2 and "no such scenario file" in r.stderr


def test_ground_height_of_the_terrains():
    assert ground_level(Terrain(), 3.0, 1.0) == 0.0
    slope = Terrain(kind="slope", angle_deg=10.0, axis="x", at=1.0)
    assert ground_level(slope, 0.5, 0.0) == 0.0
    assert ground_level(slope, 2.0, 0.0) == pytest.approx(0.1763, abs=1e-4)
    steps = Terrain(kind="steps", height=0.03, at_x=(0.4, 0.7))
    assert ground_level(steps, 0.8, 0.0) == pytest.approx(0.06)


def test_body_clearance_sees_the_body_on_an_edge():
    import numpy as np

    from ragno.experiment.metrics import body_clearance
    from ragno.scenario import Obstacle, Scenario

    step = Scenario(
        name="s", duration=1.0, terrain=Terrain(kind="steps", height=0.08, at_x=(0.45,))
    )
    level = np.array([[0.0, 0.0, 0.0, 0.073, 0.0, 0.0, 0.0]])
    assert body_clearance(level, step) == pytest.approx(0.073 - 0.025)
    # the front half of the body over the step, 2 cm above its top: 2 cm
    over = np.array([[0.0, 0.40, 0.0, 0.125, 0.0, 0.0, 0.0]])
    assert body_clearance(over, step) == pytest.approx(0.02)
    # nose up 10 degrees, 1 cm lower: the rear corner is the lowest point
    pitched = over.copy()
    pitched[0, 5], pitched[0, 1] = -0.17, 0.6
    assert body_clearance(pitched, step) < 0.02
    box = Obstacle(x=0.6, y=0.0, size_x=0.3, size_y=1.0, height=0.08)
    block = Scenario(name="b", duration=1.0, terrain=Terrain(obstacles=(box,)))
    assert body_clearance(over, block) == pytest.approx(0.02)  # its front over the block
    on = np.array([[0.0, 0.6, 0.0, 0.09, 0.0, 0.0, 0.0]])
    assert body_clearance(on, block) < 0.0  # the body inside the block: touching


def test_a_lockstep_run_waits_for_its_last_ticks_messages():
    """The last tick's truth pose (a lower priority than the clock) and the gait's answer
    to it can come after its clock: the figures wait for them rather than end without."""
    import threading
    import time

    from ragno.experiment.metrics import Recorder
    from ragno.experiment.runner import _wait_last_tick
    from ragno.msgs import BodyPose, Clock, GaitPhase, JointState

    def stamped(msg, t):
        msg.header.stamp.FromNanoseconds(int(round(t * 1e9)))
        return msg

    rec = Recorder()
    for k in range(3):
        t = 0.02 * k
        rec.on_clock(Clock(sim_time=t, tick=k + 1, lockstep=True))
        rec.on_joints(stamped(JointState(), t))
        if k < 2:  # the last tick's pose and the gait's answer to it are late
            rec.on_pose(stamped(BodyPose(x=0.01 * k), t))
            rec.on_phase(stamped(GaitPhase(), t))
            rec.on_odometry(stamped(BodyPose(), t))
    assert not rec.has_tick(0.04) and rec.has_tick(0.02)

    def late():
        time.sleep(0.3)
        rec.on_pose(stamped(BodyPose(x=0.02), 0.04))
        rec.on_phase(stamped(GaitPhase(), 0.04))
        rec.on_odometry(stamped(BodyPose(), 0.04))

    th = threading.Thread(target=late)
    t0 = time.monotonic()
    th.start()
    _wait_last_tick(rec, 5.0)
    th.join()
    assert rec.has_tick(0.04) and 0.25 < time.monotonic() - t0 < 4.0
    assert max(p[0] for p in rec.poses) == pytest.approx(0.04)
