"""End to end: `ragno run scenarios/obstacle-avoid.yaml --profile vision` walks around the box.

Real router, gait, planner, vision and MuJoCo sim with its EGL camera, over Zenoh, in
lockstep (the gait's timing does not depend on this 2-core machine's load; vision and
the planner run on wall time beside it).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
RAGNO = str(Path(sys.executable).with_name("ragno"))


@pytest.mark.slow
def test_walks_around_the_box_to_the_goal(tmp_path):
    log = tmp_path / "run.log"
    t0 = time.monotonic()
    r = subprocess.run(
        [
            RAGNO,
            "run",
            "scenarios/obstacle-avoid.yaml",
            "--profile",
            "vision",
            "--lockstep",
            "--json",
            "--log",
            str(log),
            "--timeout",
            "90",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    wall = time.monotonic() - t0
    out = log.read_text(errors="replace")[-4000:] if log.exists() else ""
    assert r.returncode == 0, r.stderr[-3000:] + out
    m = json.loads(r.stdout)
    assert m["goal_reached"], (m, out)
    assert m["goal_distance_m"] < 0.1 and m["time_to_goal_s"] is not None
    ob = m["obstacles"][0]
    assert ob["min_clearance_m"] > 0.0, m  # no foot or body touched the box
    assert ob["body_clearance_m"] > 0.05, m
    # Around, not through: the box spans y = -0.15..0.15 and the robot's footprint is
    # ~0.16 m wide on each side, so passing it needs more than 0.3 m off the line.
    assert m["max_deviation_m"] > 0.3, m
    assert "detours -0." in log.read_text() or "detours +0." in log.read_text()
    assert not m["fell"]
    print(
        f"time to goal {m['time_to_goal_s']} s sim, clearance {ob['min_clearance_m']} m, "
        f"deviation {m['max_deviation_m']} m, wall {wall:.1f} s"
    )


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
