"""Odometry drift against ground truth: the drift figure itself, and a walk with turns on the
stack (sim camera, vision's fused pose, gait, recorder) in lockstep."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ragno.experiment.drift import drift, read_tracks, run_case, scenario_text
from ragno.scenario import parse_scenario


def _track(t, x, y, yaw):
    return np.stack([t, x, y, yaw], axis=1)


def test_drift_is_the_end_error_over_the_distance_walked():
    t = np.arange(0, 10.0, 0.02)
    truth = _track(t, 0.1 * t, 0 * t, 0 * t)  # 1 m straight
    est = _track(t, 0.1 * t, 0.002 * t, 0 * t)  # 2 cm off sideways at the end
    d = drift(truth, est)
    assert d["distance_m"] == pytest.approx(0.998, abs=0.01)
    assert d["end_error_m"] == pytest.approx(0.02, abs=1e-3)
    assert d["end_error_pct"] == pytest.approx(2.0, abs=0.05)
    # Both are taken relative to their first pose: an estimate started elsewhere, turned,
    # with the same motion, has no error.
    c, s = math.cos(1.0), math.sin(1.0)
    moved = _track(t, 5 + c * 0.1 * t, 3 + s * 0.1 * t, 1.0 + 0 * t)
    assert drift(truth, moved)["end_error_m"] == pytest.approx(0.0, abs=1e-9)


def test_every_path_is_a_valid_scenario_of_about_5_m():
    for path in ("square", "figure8", "slalom"):
        for ground in ("flat", "rough"):
            sc = parse_scenario(scenario_text(path, ground))
            walked = 0.0
            for a, b in zip(sc.timeline[:-1], sc.timeline[1:], strict=True):
                walked += a.velocity.vx * (b.t - a.t)
            assert 4.5 <= walked <= 5.5, (path, walked)


@pytest.mark.timeout(1800)
def test_fused_pose_drifts_less_than_2_percent_on_a_square(tmp_path):
    """The square (four 1.25 m sides, turns in place) on flat ground, lockstep: the fused
    pose ends within the issue's 2 % of the distance walked, for (nearly) every frame, and
    far better than the legs alone. (On the slalom it does not yet: docs/odometry.md.)"""
    r = run_case("square", "flat", workdir=tmp_path)
    assert not r["fell"]
    fused, legs = r["fused"], r["legs"]
    walking_s = fused["distance_m"] / 0.15
    assert fused["samples"] >= 0.8 * 10 * walking_s, fused  # 10 frames a second
    assert fused["end_error_pct"] <= 2.0, r
    assert fused["end_error_m"] * 3 <= legs["end_error_m"], r


def test_read_tracks_needs_a_recording(tmp_path):
    with pytest.raises(OSError):
        read_tracks(tmp_path / "missing.mcap")
