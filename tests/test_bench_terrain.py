"""bench/bench_terrain.py's verdicts: a case walked past its mark; a drop refused at its edge."""

from __future__ import annotations

import importlib.util
from pathlib import Path

_SPEC = importlib.util.spec_from_file_location(
    "bench_terrain", Path(__file__).resolve().parent.parent / "bench" / "bench_terrain.py"
)
bench = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bench)


def _m(x: float, margin: float = 0.01, clearance: float = 0.01, fell: bool = False) -> dict:
    return {
        "fell": fell,
        "min_stability_margin_m": margin,
        "min_body_clearance_m": clearance,
        "final_pose": {"x": x},
    }


def test_a_case_passes_past_its_mark_and_fails_short_of_it_or_touching():
    assert bench._passed(_m(0.70), 0.65) == (True, "")
    ok, why = bench._passed(_m(0.60), 0.65)
    assert not ok and "x 0.60 < 0.65" in why
    ok, why = bench._passed(_m(0.70, clearance=-0.001), 0.65)
    assert not ok and "body touched" in why


def test_a_drop_case_passes_only_refused_before_its_edge_and_standing():
    before = bench.EDGE - bench.REFUSE_BEFORE
    assert bench._passed(_m(before - 0.05), None) == (True, "")
    ok, why = bench._passed(_m(before + 0.1), None)  # walked over it: not refused
    assert not ok and "not refused" in why
    ok, why = bench._passed(_m(before - 0.05, fell=True), None)
    assert not ok and "fell" in why
    stems = {stem: x for _, stem, x, _ in bench.CASES}
    assert stems["terrain-step-down-10"] is None and stems["terrain-step-down-08"] > bench.EDGE
