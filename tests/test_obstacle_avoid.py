"""End to end: `ragno run scenarios/obstacle-avoid.yaml --profile vision` walks around the box.

Real router, gait, planner, vision and MuJoCo sim with its EGL camera, over Zenoh, in
lockstep: the sim waits for the gait, the planner and vision (services/sim/README.md,
Lockstep parties), so a run does not depend on this 2-core machine's load.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
RAGNO = str(Path(sys.executable).with_name("ragno"))


def _run(scenario: str, tmp_path, name: str, lockstep: bool = True) -> tuple[dict, str, float]:
    """`ragno run SCENARIO --profile vision [--lockstep] --json`: metrics, log, wall s."""
    log = tmp_path / f"{name}.log"
    t0 = time.monotonic()
    r = subprocess.run(
        [
            RAGNO,
            "run",
            scenario,
            "--profile",
            "vision",
            *(["--lockstep"] if lockstep else []),
            "--json",
            "--log",
            str(log),
            "--timeout",
            "900",
        ],
        capture_output=True,
        text=True,
        timeout=960,
        cwd=REPO,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    wall = time.monotonic() - t0
    out = log.read_text(errors="replace") if log.exists() else ""
    assert r.returncode == 0, r.stderr[-3000:] + out[-4000:]
    return json.loads(r.stdout), out, wall


@pytest.fixture(scope="module")
def two_lockstep_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("avoid")
    return [_run("scenarios/obstacle-avoid.yaml", tmp, f"run{k}") for k in (1, 2)]


# A run takes 40-50 s of wall time on a quiet 2-core host, several minutes on a loaded one.
RUN_TIMEOUT_S = 2000


@pytest.mark.slow
@pytest.mark.timeout(RUN_TIMEOUT_S)
def test_walks_around_the_box_to_the_goal(two_lockstep_runs):
    m, out, wall = two_lockstep_runs[0]
    assert m["goal_reached"], (m, out[-4000:])
    assert m["goal_distance_m"] < 0.1 and m["time_to_goal_s"] is not None
    ob = m["obstacles"][0]
    assert ob["min_clearance_m"] > 0.0, m  # no foot or body touched the box
    assert ob["body_clearance_m"] > 0.05, m
    # Around, not through: the box spans y = -0.15..0.15 and the robot's footprint is
    # ~0.16 m wide on each side, so passing it needs more than 0.3 m off the line.
    assert m["max_deviation_m"] > 0.3, m
    assert "route: " in out and "party timeouts" not in out
    assert not m["fell"]
    print(
        f"time to goal {m['time_to_goal_s']} s sim, clearance {ob['min_clearance_m']} m, "
        f"deviation {m['max_deviation_m']} m, wall {wall:.1f} s"
    )


@pytest.mark.slow
@pytest.mark.timeout(RUN_TIMEOUT_S)
def test_two_lockstep_runs_walk_the_same_path(two_lockstep_runs):
    """Vision, the planner and the reflex tick on sim time and the sim waits for them: the
    same route around the box whatever the load. Most pairs are equal to the last digit;
    on a host at load 40-66 one pair reached the goal a tick apart (19.66 s and 19.68 s),
    with no reflex event in either run: a cause not found yet (docs/planning.md)."""
    (a, out, _), (b, _, _) = two_lockstep_runs
    assert "lockstep_parties='planner,reflex,vision'" in out
    pa, pb = a["final_pose"], b["final_pose"]
    assert math.hypot(pa["x"] - pb["x"], pa["y"] - pb["y"]) < 0.03, (pa, pb)
    assert abs(a["time_to_goal_s"] - b["time_to_goal_s"]) < 0.5, (a, b)
    assert abs(a["max_deviation_m"] - b["max_deviation_m"]) < 0.03, (a, b)
    assert abs(a["odometry_error_m"] - b["odometry_error_m"]) < 0.03, (a, b)
    for oa, ob in zip(a["obstacles"], b["obstacles"], strict=True):
        assert abs(oa["min_clearance_m"] - ob["min_clearance_m"]) < 0.03, (oa, ob)


@pytest.mark.slow
@pytest.mark.timeout(RUN_TIMEOUT_S)
def test_two_waypoints_past_two_boxes_one_turned(tmp_path):
    """Issue 13's case: the robot touched the first box and stalled 1.6 m from the goal."""
    m, out, wall = _run("scenarios/two-boxes.yaml", tmp_path, "two-boxes")
    assert m["goal_reached"], (m, out[-4000:])
    assert all(ob["min_clearance_m"] > 0.0 for ob in m["obstacles"]), m
    assert not m["fell"]
    print(f"two boxes: {m['time_to_goal_s']} s sim, {m['obstacles']}, wall {wall:.1f} s")


def test_scenario_obstacles_are_solid_boxes_in_the_sim():
    import mujoco
    import numpy as np

    from ragno.scenario import parse_scenario
    from ragno.twin.model import build_model

    sc = parse_scenario(
        "name: o\nduration: 1\nterrain: {kind: steps, height: 0.03, at_x: 0.5}\n"
        "obstacles:\n  - {kind: box, x: 0.8, y: 0.1, size_x: 0.1, size_y: 0.3,"
        " height: 0.15, yaw_deg: 90}\n"
    )
    m = build_model(sc.terrain).model
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "obstacle0")
    assert g >= 0 and m.geom_contype[g] == 1 and m.geom_conaffinity[g] == 2  # robot collides
    top = m.geom_pos[g][2] + m.geom_size[g][2]
    assert top == pytest.approx(0.03 + 0.15)  # standing on the step
    assert np.allclose(m.geom_size[g][:2], (0.05, 0.15))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    xmat = d.geom_xmat[g].reshape(3, 3)
    assert abs(xmat[1, 0]) == pytest.approx(1.0)  # yawed 90 degrees


def test_goal_and_clearance_metrics():
    import numpy as np

    from ragno.experiment.metrics import goal_metrics
    from ragno.scenario import parse_scenario

    sc = parse_scenario(
        "name: o\nduration: 9\nobstacles:\n  - {kind: box, x: 1.0, y: 0.0, "
        "size_x: 0.1, size_y: 0.3}\npath:\n  - {x: 2.0, y: 0.0}\n"
    )
    t = np.linspace(0, 8, 81)
    y = 0.45 * np.sin(np.pi * t / 8)  # an arc around the box
    p = np.column_stack([t, 2.0 * t / 8, y, np.full_like(t, 0.07), 0 * t, 0 * t, 0 * t])
    m = goal_metrics(p, sc)
    assert m["goal_reached"] and m["time_to_goal_s"] == pytest.approx(7.7, abs=0.2)
    assert m["max_deviation_m"] == pytest.approx(0.45, abs=1e-3)
    ob = m["obstacles"][0]
    assert 0.0 < ob["min_clearance_m"] < ob["body_clearance_m"]
    straight = p.copy()
    straight[:, 2] = 0.0  # through the box
    assert goal_metrics(straight, sc)["min_clearance_m"] == 0.0
