"""`ragno sweep`: spec parsing and its errors, cases, a local sweep with a case past its time,
resume, and the same cases on a local Ray cluster giving the same table."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from ragno.experiment import sweep_case
from ragno.experiment.sweep_spec import SpecError, parse_spec
from ragno.experiment.sweep_table import differences, flatten, read_rows

REPO = Path(__file__).resolve().parent.parent
RAGNO = str(Path(sys.executable).with_name("ragno"))
BASE = """\
name: sweep-base
terrain: {kind: flat, friction: 1.0}
gait: {type: tripod, step_height: 0.02}
timeline:
  - {t: 0.2, velocity: {vx: 0.08, vy: 0.06}}
duration: 1.2
"""
STEPS = """\
name: steps-base
terrain: {kind: steps, height: 0.02, at_x: [0.3]}
timeline:
  - {t: 0.0, velocity: {vx: 0.03}}
duration: 1.0
"""


@pytest.fixture
def base_dir(tmp_path) -> Path:
    (tmp_path / "base.yaml").write_text(BASE)
    (tmp_path / "steps.yaml").write_text(STEPS)
    return tmp_path


def _spec(base_dir: Path, body: str, base: str = "base.yaml"):
    return parse_spec(f"name: t\nbase: {base}\n{body}", "spec.yaml", base_dir)


# ------------------------------------------------------------------------- the spec
def test_grid_crossed_with_cases_sets_each_parameter(base_dir):
    spec = _spec(
        base_dir,
        "set: {seed: 5}\n"
        "grid: {friction: [0.2, 0.8], softness: [0, 0.5]}\n"
        "cases: [{gait: wave, speed: 0.05}, {slope_deg: 8, gait.cycle_period: 2.0}]\n",
    )
    assert len(spec.cases) == 8
    assert spec.params == [
        "friction",
        "softness",
        "gait",
        "speed",
        "slope_deg",
        "gait.cycle_period",
    ]
    wave = spec.cases[3].scenario
    assert spec.cases[3].params == {"gait": "wave", "speed": 0.05, "friction": 0.8, "softness": 0.5}
    assert wave["gait"]["type"] == "wave" and wave["seed"] == 5
    assert wave["terrain"] == {"kind": "flat", "friction": 0.8, "softness": 0.5}
    v = wave["timeline"][0]["velocity"]  # 0.1 m/s at 0.08, 0.06 -> 0.05, direction kept
    assert v["vx"] == pytest.approx(0.04) and v["vy"] == pytest.approx(0.03)
    slope = spec.cases[4].scenario
    assert slope["terrain"] == {"kind": "slope", "friction": 0.2, "softness": 0, "angle_deg": 8}
    assert slope["gait"] == {"type": "tripod", "step_height": 0.02, "cycle_period": 2.0}
    # every case's file is a scenario of its own
    assert yaml.safe_load(spec.cases[4].text) == slope


def test_step_height_on_a_steps_base_and_case_ids_by_content(base_dir):
    spec = _spec(base_dir, "grid: {step_m: [0.01, 0.03]}\n", base="steps.yaml")
    assert [c.scenario["terrain"]["height"] for c in spec.cases] == [0.01, 0.03]
    again = _spec(base_dir, "cases: [{step_m: 0.03}]\n", base="steps.yaml")
    assert again.cases[0].id == spec.cases[1].id  # same scenario, same id: resume finds it
    assert len({c.id for c in spec.cases}) == 2


@pytest.mark.parametrize(
    "body, field, words",
    [
        ("grid: {fricton: [1]}\n", "grid.fricton", "unknown parameter"),
        ("grid: {friction: [0.5, 9]}\n", "grid.friction", "above the maximum"),
        ("grid: {gait: [tripod, trot]}\n", "grid.gait", "not one of"),
        ("grid: {friction: []}\n", "grid.friction", "empty"),
        ("grid: {friction: [1, 1]}\n", "grid.friction", "twice"),
        ("cases: [{gait.step_height: 0.2}]\n", "cases[0].gait.step_height", "maximum"),
        ("cases: [{speed: -1}]\n", "cases[0].speed", "not a speed"),
        ("grid: {step_m: [0.02]}\n", "grid.step_m", "steps"),
        ("grid: {gait: [wave]}\ncases: [{gait: tripod}]\n", "cases[0].gait", "also in the grid"),
        ("grid: {seed: [1]}\nplot: [speed]\n", "plot[0]", "no metric"),
        ("grid: {seed: [1]}\ntimeout: -3\n", "timeout", "positive"),
        ("grid: {seed: [1]}\nworkers: 3\n", "workers", "unknown key"),
        ("set: {seed: 2}\n", "grid", "nothing to vary"),
        ("cases: [{seed: 1}, {seed: 1}]\n", "cases", "same scenario"),
    ],
)
def test_a_bad_spec_names_the_field(base_dir, body, field, words):
    with pytest.raises(SpecError) as e:
        _spec(base_dir, body)
    assert e.value.where.startswith(field), str(e.value)
    assert words in str(e.value)
    assert str(e.value).startswith("spec.yaml: ")


def test_a_missing_or_invalid_base_is_named(base_dir):
    with pytest.raises(SpecError, match="base: no scenario file"):
        _spec(base_dir, "grid: {seed: [1]}\n", base="nope.yaml")
    (base_dir / "broken.yaml").write_text("name: b\nduration: -1\n")
    with pytest.raises(SpecError, match="base: the base scenario is not valid"):
        _spec(base_dir, "grid: {seed: [1]}\n", base="broken.yaml")


def test_cli_refuses_a_bad_spec_with_exit_2(base_dir):
    (base_dir / "bad.yaml").write_text("name: b\nbase: base.yaml\ngrid: {softness: [2]}\n")
    r = subprocess.run(
        [RAGNO, "sweep", str(base_dir / "bad.yaml")], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2
    assert "grid.softness" in r.stderr and "above the maximum" in r.stderr


# -------------------------------------------------------------------- one case, the table
def test_a_hung_case_is_killed_with_its_process_group():
    t0 = time.monotonic()
    code, _, _, killed = sweep_case._supervise(["sh", "-c", "sleep 60 & sleep 60"], 1.0, None)
    assert killed and code is not None and time.monotonic() - t0 < 15


def test_flatten_and_differences():
    row = {
        "case": "a",
        "index": 0,
        "params": {"friction": 0.2},
        "status": "ok",
        "wall_s": 3.0,
        "metrics": {
            "scenario": "x",
            "final_pose": {"x": 1.0, "y": 0.5, "yaw_deg": 3.0},
            "clamp_reasons": ["p", "q"],
            "rtf": 2.0,
            "distance_m": 1.1,
        },
    }
    flat = flatten(row, ["friction"])
    assert flat["friction"] == 0.2 and flat["final_x_m"] == 1.0 and flat["clamp_reasons"] == "p; q"
    assert "scenario" not in flat
    other = {**flat, "rtf": 9.0, "wall_s": 1.0, "host": "elsewhere"}
    assert differences([flat], [other]) == []  # wall-clock columns only
    assert differences([flat], [{**other, "distance_m": 1.2}]) == ["case a: distance_m: 1.1 != 1.2"]


# ------------------------------------------------------------------- whole sweeps (slow)
SWEEP = """\
name: sweep-test
base: base.yaml
timeout: {timeout}
cases:
  - {{speed: 0.06}}
  - {{speed: 0.1, friction: 0.5}}
  - {{speed: 0.1, gait: wave}}
{extra}"""
# A case that cannot end within the timeout (an hour of sim): recorded, the sweep goes on.
# The timeout covers the stack's start too (a few seconds here, tens on a loaded machine);
# the sweep waits it out once for the hung case, so it is no longer than it must be.
LONG = "  - {speed: 0.1, duration: 3600}\n"
TIMEOUT_S = 30


def _sweep(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [RAGNO, "sweep", *args], capture_output=True, text=True, timeout=timeout, cwd=REPO
    )


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    (d / "base.yaml").write_text(BASE)
    (d / "spec.yaml").write_text(SWEEP.format(timeout=TIMEOUT_S, extra=LONG))
    r = _sweep(str(d / "spec.yaml"), "--out", str(d / "out"), "--workers", "2")
    return d, r


# A whole sweep takes minutes on a loaded 2-core machine, a Ray head up to a few more.
SWEEP_TEST_TIMEOUT_S = 1200


@pytest.mark.slow
@pytest.mark.timeout(SWEEP_TEST_TIMEOUT_S)
def test_local_sweep_records_each_case_and_goes_on_past_a_hung_one(local_sweep):
    d, r = local_sweep
    assert r.returncode == 1, r.stderr[-3000:]  # one case timed out
    out = d / "out"
    with open(out / "results.csv") as f:
        table = list(csv.DictReader(f))
    assert [t["status"] for t in table] == ["ok", "ok", "ok", "timeout"], r.stderr[-2000:]
    assert "within" in table[3]["error"]
    ok = table[:3]
    assert [t["speed"] for t in ok] == ["0.06", "0.1", "0.1"]
    assert [t["final_gait"] for t in ok] == ["tripod", "tripod", "wave"]
    # each walked as its case says: tripod at 0.1 m/s faster than at 0.06, the wave slower
    speeds = [float(t["steady_speed_mps"]) for t in ok]
    assert speeds[1] > speeds[0] * 1.3 and speeds[2] < speeds[1] * 0.7, speeds
    assert all(float(t["final_y_m"]) > 0.01 for t in ok)  # the velocity's direction kept
    import pyarrow.parquet as pq

    assert pq.read_table(out / "results.parquet").num_rows == 4
    assert (out / "overview.png").stat().st_size > 5000
    assert (out / "plots" / "steady_speed_mps-vs-speed.png").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["ok"], summary["timeout"], summary["ran_now"]) == (3, 1, 4)
    assert "left" in r.stderr and "4/4" in r.stderr  # the progress and its estimate


@pytest.mark.slow
@pytest.mark.timeout(SWEEP_TEST_TIMEOUT_S)
def test_resume_runs_only_the_missing_case_and_lockstep_repeats_it(local_sweep, tmp_path):
    d, _ = local_sweep
    out = tmp_path / "out"
    subprocess.run(["cp", "-r", str(d / "out"), str(out)], check=True)
    before = read_rows(out)
    lines = (out / "results.jsonl").read_text().splitlines()
    hung = [x for x in lines if json.loads(x)["status"] == "timeout"]
    done = [x for x in lines if json.loads(x)["status"] == "ok"]
    dropped = json.loads(done[1])["case"]
    # as if killed while case 1 ran: its line gone, the last one written cut short (an ok
    # case's: the hung case, recorded as such, is not run again and its timeout not waited)
    (out / "results.jsonl").write_text("\n".join([*hung, done[0], *done[2:]])[:-5])
    r = _sweep("--resume", str(out))  # the spec found from the folder
    assert r.returncode == 1, r.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ran_now"] == 2, summary  # the dropped case and the cut line's case
    after = read_rows(out)
    assert [a["case"] for a in after] == [b["case"] for b in before]
    assert dropped in {a["case"] for a in after}
    ok = [b for b in before if b["status"] == "ok"]
    assert differences(ok, [a for a in after if a["status"] == "ok"]) == []


@pytest.mark.slow
@pytest.mark.timeout(SWEEP_TEST_TIMEOUT_S)
def test_ray_sweep_gives_the_same_table_as_the_local_one(local_sweep, tmp_path):
    pytest.importorskip("ray", reason="the extra `cluster` (make test installs it)")
    from ray_cluster import RayHead

    d, _ = local_sweep
    (d / "spec-ray.yaml").write_text(SWEEP.format(timeout=TIMEOUT_S, extra=""))
    head = RayHead(num_cpus=2)
    try:
        head.start()
        r = _sweep(str(d / "spec-ray.yaml"), "--out", str(tmp_path / "ray"), "--ray", head.address)
    finally:
        head.stop()
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert summary["backend"] == f"ray {head.address}" and summary["ok"] == 3
    local = [x for x in read_rows(d / "out") if x["status"] == "ok"]
    remote = read_rows(tmp_path / "ray")
    assert [x["case"] for x in remote] == [x["case"] for x in local]
    assert differences(local, remote) == []


def test_plots_per_gait_and_per_category(tmp_path):
    from ragno.experiment import sweep_plot

    rows = [
        {
            "case": f"c{i}",
            "status": "ok",
            "gait": g,
            "friction": f,
            "leveling": lv,
            "steady_speed_mps": 0.1 * f + (0.05 if g == "tripod" else 0.0),
        }
        for i, (g, f, lv) in enumerate(
            (g, f, lv) for g in ("tripod", "wave") for f in (0.2, 1.0) for lv in (True, False)
        )
    ]
    rows.append({"case": "x", "status": "failed", "gait": "wave", "friction": 0.6})
    params = ["gait", "friction", "leveling"]
    assert sweep_plot.numeric_params(rows, params) == ["friction"]
    assert sweep_plot.series_key(rows, params) == "gait"
    assert sweep_plot.series_key(rows, ["friction", "leveling"]) == "leveling"
    files = sweep_plot.plot_all(rows, params, ("steady_speed_mps", "max_tilt_deg"), tmp_path)
    # no tilt in any row: only the speed plot, and the overview
    assert [f.name for f in files] == ["overview.png", "steady_speed_mps-vs-friction.png"]
    assert all(f.stat().st_size > 3000 for f in files)


def test_a_failed_case_is_tried_again_but_not_a_timed_out_one(monkeypatch):
    calls = []

    def fake_run_case(text, case_id, timeout, workdir, running):
        calls.append(case_id)
        status = {"f": "failed", "t": "timeout"}[case_id[0]]
        return {"case": case_id, "status": status, "error": "x", "metrics": None}

    monkeypatch.setattr(sweep_case, "run_case", fake_run_case)
    assert sweep_case.run_case_retrying("", "f1", retries=2)["attempts"] == 3
    assert sweep_case.run_case_retrying("", "t1", retries=2)["attempts"] == 1
    assert calls == ["f1", "f1", "f1", "t1"]
