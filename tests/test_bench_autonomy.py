"""bench/bench_autonomy.py's fields: seeded, with a free way on the true map, and its summary."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

from ragno.scenario import parse_scenario

_SPEC = importlib.util.spec_from_file_location(
    "bench_autonomy", Path(__file__).resolve().parent.parent / "bench" / "bench_autonomy.py"
)
bench = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bench)


def test_a_field_is_seeded_has_a_free_way_and_is_a_valid_scenario():
    a, b = bench.make_field(7), bench.make_field(7)
    assert a == b and a != bench.make_field(8)
    d = math.hypot(*a["goal"])
    assert 3.0 <= d <= 4.0 and a["shortest_m"] >= d - 1e-6
    assert a["boxes"] and all(b["height"] > 0 for b in a["boxes"])
    sc = parse_scenario(bench.scenario_text(a))
    assert len(sc.terrain.obstacles) == len(a["boxes"]) and sc.goal.x == a["goal"][0]


def test_the_true_map_knows_a_wall_and_walks_over_a_low_bar():
    wall = {"kind": "box", "x": 1.5, "y": 0.0, "size_x": 0.1, "size_y": 8.0, "yaw_deg": 0.0}
    assert bench.true_route([{**wall, "height": 0.15}], (3.0, 0.0)) is None
    bar = bench.true_route([{**wall, "height": bench.CLIMBABLE_M}], (3.0, 0.0))
    assert bar is not None and len(bar.waypoints) == 1  # straight over it


def test_the_summary_counts_successes_touches_and_failure_causes():
    runs = [
        {"success": True, "touched": False, "time_to_goal_s": 30.0, "path_ratio": 1.1},
        {"success": False, "failure": "odometry", "touched": False, "odometry_error_m": 0.2},
        {"success": False, "failure": "short", "touched": True},
    ]
    s = bench.summary(runs, lockstep=True)
    assert s["success_rate"] == pytest.approx(1 / 3, abs=1e-3) and s["touches"] == 1
    assert (s["failures_odometry"], s["failures_other"]) == (1, 1) and not s["goal_met"]


def test_a_goal_run_is_cut_after_the_first_pose_at_the_goal_not_when_it_was_noticed():
    """The runner notices the goal at the latest pose when it looks (a few poses late on a
    loaded host); the figures must end GOAL_LINGER_S after the first pose there."""
    from types import SimpleNamespace

    from ragno.experiment.metrics import Recorder
    from ragno.experiment.runner import GOAL_LINGER_S, _until_linger

    rec = Recorder()
    for k in range(200):
        t = 0.02 * k
        rec.poses.append((t, 0.01 * k, 0.0, 0.07, 0.0, 0.0, 0.0))
        rec.odometry_track.append((t, 0.0095 * k, 0.0, 0.0))
    goal = SimpleNamespace(x=1.005, y=0.0)  # first within 0.10 m at k = 91 (x = 0.91)
    rec.reached = 0.02 * 120  # noticed late
    _until_linger(rec, SimpleNamespace(goal=goal))
    end = 0.02 * 91 + GOAL_LINGER_S
    assert max(p[0] for p in rec.poses) == pytest.approx(end)
    assert rec.odometry[0] == pytest.approx(end) and rec.odometry == rec.odometry_track[-1]


@pytest.mark.slow
def test_a_terminated_bench_stops_its_stacks_at_once(tmp_path):
    """SIGTERM to a bench running two fields at once (two stacks, a worker thread each)
    stops both stacks and exits; it does not wait for the fields' runs to finish (they
    would take minutes more)."""
    from conftest import RAGNO, terminate_when_up

    argv = [RAGNO, "bench", "autonomy", "--fields", "2", "--jobs", "2", "--json"]
    terminate_when_up(argv, tmp_path / "bench.log", "sim", count=2, exit_s=40)
