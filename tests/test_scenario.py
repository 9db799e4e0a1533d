"""Scenario files: every file in scenarios/ is valid; bad ones give errors that name the line."""

from __future__ import annotations

from pathlib import Path

import pytest

from ragno.scenario import (
    GAIT_PARAMS,
    FieldSpec,
    ScenarioError,
    load_scenario,
    parse_scenario,
    register_gait_param,
)

REPO = Path(__file__).resolve().parent.parent
GOOD = """\
name: slope-walk
terrain: {kind: slope, angle_deg: 10, axis: x, friction: 1.0, softness: 0.0}
start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
gait: {type: tripod}
timeline:
  - {t: 0.0, velocity: {vx: 0.10, vy: 0.0, wz: 0.0}}
  - {t: 6.0, gait: {type: wave}}
duration: 12.0
"""


def error_of(text: str) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, "s.yaml")
    return info.value


@pytest.mark.parametrize("path", sorted((REPO / "scenarios").glob("*.yaml")), ids=lambda p: p.name)
def test_repository_scenarios_are_valid(path):
    s = load_scenario(path)
    assert s.name and s.duration > 0
    assert s.terrain.kind in ("flat", "slope", "steps", "rough", "holes")


def test_the_issue_example_parses():
    s = parse_scenario(GOOD)
    assert s.terrain.kind == "slope" and s.terrain.angle_deg == 10.0 and s.terrain.axis == "x"
    assert s.gait.type == "tripod" and s.duration == 12.0
    assert [e.t for e in s.timeline] == [0.0, 6.0]
    assert s.timeline[0].velocity.vx == pytest.approx(0.10)
    assert s.timeline[1].line == 7
    now = s.commanded_at(7.0)
    assert now.gait.type == "wave" and now.velocity.vx == pytest.approx(0.10)
    assert s.commanded_at(1.0).gait.type == "tripod"


def test_defaults_for_a_minimal_file():
    s = parse_scenario("name: m\nduration: 1\n")
    assert s.terrain.kind == "flat" and s.terrain.friction == 1.0 and s.terrain.softness == 0.0
    assert (s.start.x, s.start.y, s.start.yaw_deg) == (0.0, 0.0, 0.0)
    assert s.timeline == ()


@pytest.mark.parametrize(
    "old,new,line,words",
    [
        ("friction: 1.0", "fricton: 1.0", 2, "unknown key 'fricton'"),
        ("axis: x", "axis: z", 2, "'z' is not one of"),
        ("vx: 0.10", "vx: fast", 6, "'fast' is not a number"),
        ("vx: 0.10", "vx: 9.0", 6, "above the maximum"),
        ("{type: wave}", "{type: gallop}", 7, "'gallop' is not one of"),
        ("{type: wave}", "{tpye: wave}", 7, "unknown key 'tpye'"),
        ("t: 6.0", "t: 60.0", 7, "after the end"),
        ("duration: 12.0", "duration: -1", 8, "below the minimum"),
        ("softness: 0.0", "softness: 2", 2, "above the maximum"),
        ("start: {x: 0.0,", "start: {x: .nan,", 3, "not a finite number"),
    ],
)
def test_bad_values_name_their_line(old, new, line, words):
    assert old in GOOD
    err = error_of(GOOD.replace(old, new))
    assert err.line == line, str(err)
    assert str(err).startswith(f"s.yaml:{line}:")
    assert words in str(err)


def test_unknown_top_level_key_names_its_line():
    err = error_of(GOOD + "colour: red\n")
    assert err.line == 9 and "unknown key 'colour'" in str(err)


def test_block_style_errors_point_at_the_key():
    text = "name: b\nduration: 5\nterrain:\n  kind: steps\n  height: 0.03\n  at_x: [0.5, 0.4]\n"
    err = error_of(text)
    assert err.line == 6 and "must increase" in str(err)
    err = error_of("name: b\nduration: 5\ngait:\n  type: wave\n  step_height: 0.5\n")
    assert err.line == 5 and "step_height" in str(err)


def test_structural_errors():
    err = error_of("name: ok\nduration: [1,\n")
    assert "not valid YAML" in str(err) and err.line == 3
    assert "not valid YAML" in str(error_of("name: a\n  bad: indent\n"))
    assert "the file is empty" in str(error_of(""))
    assert error_of("name: a\nname: b\nduration: 1\n").line == 2  # duplicate
    assert "needs 'duration'" in str(error_of("name: a\n"))
    assert "terrain (slope) needs angle_deg" in str(
        error_of("name: a\nduration: 1\nterrain: {kind: slope}\n")
    )
    assert "kind" in str(error_of("name: a\nduration: 1\nterrain: {kind: lava}\n"))
    # A key of another terrain kind is unknown for this one.
    assert error_of("name: a\nduration: 1\nterrain: {kind: flat, amplitude: 0.1}\n").line == 3
    err = error_of(GOOD.replace("t: 6.0", "t: 5.0").replace("t: 0.0", "t: 5.5"))
    assert "time order" in str(err) and err.line == 7
    assert "besides t" in str(error_of("name: a\nduration: 2\ntimeline:\n  - {t: 1}\n"))
    assert error_of("name: a\nduration: 2\ntimeline:\n  - {t: 1, jump: 1}\n").line == 4


def test_missing_file_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nduration: 3\nterrain: {kind: holes, size: 0.05}\n")
    with pytest.raises(ScenarioError, match=r"bad\.yaml:3: terrain \(holes\) needs at_x"):
        load_scenario(bad)


def test_gait_parameters_are_an_open_validated_table():
    s = parse_scenario(
        "name: g\nduration: 3\ngait: {type: ripple, step_height: 0.02, "
        "duty_factor: 0.7, leveling: true}\n"
    )
    assert s.gait.params == {"step_height": 0.02, "duty_factor": 0.7, "leveling": True}
    assert "not true or false" in str(
        error_of("name: g\nduration: 3\ngait: {type: wave, leveling: 3}\n")
    )
    register_gait_param("swing_profile_k", FieldSpec("float", 0.0, 1.0))
    try:
        s = parse_scenario("name: g\nduration: 3\ngait: {type: wave, swing_profile_k: 0.5}\n")
        assert s.gait.params["swing_profile_k"] == 0.5
    finally:
        GAIT_PARAMS.pop("swing_profile_k")


def test_every_terrain_kind_and_its_lists():
    s = parse_scenario(
        "name: h\nduration: 3\nterrain: {kind: holes, size: 0.06, "
        "at_x: [0.3, 0.6], at_y: [0.1, -0.1], depth: 0.05}\n"
    )
    assert s.terrain.at_x == (0.3, 0.6) and s.terrain.at_y == (0.1, -0.1)
    s = parse_scenario("name: st\nduration: 3\nterrain: {kind: steps, height: 0.02, at_x: 0.5}\n")
    assert s.terrain.at_x == (0.5,)
    s = parse_scenario("name: r\nduration: 3\nterrain: {kind: rough, amplitude: 0.02, seed: 4}\n")
    assert s.terrain.seed == 4
    assert "one value or one per hole" in str(
        error_of(
            "name: h\nduration: 3\nterrain: {kind: holes, size: 0.06, at_x: [0.3, 0.6], "
            "at_y: [0.1, 0.2, 0.3]}\n"
        )
    )


def test_obstacles_and_path_are_validated():
    s = parse_scenario(
        "name: o\nduration: 5\nobstacles:\n"
        "  - {kind: box, x: 0.6, y: 0.0, size_x: 0.1, size_y: 0.3, height: 0.15}\n"
        "path:\n  - {x: 1.0, y: 0.0}\n  - {x: 2.0, y: 0.5, yaw_deg: 90}\n"
    )
    ob = s.obstacles[0]
    assert (ob.x, ob.size_y, ob.height, ob.yaw_deg) == (0.6, 0.3, 0.15, 0.0)
    assert s.terrain.obstacles == s.obstacles  # the sim builds them with the ground
    assert [(w.x, w.y, w.yaw_deg) for w in s.path] == [(1.0, 0.0, None), (2.0, 0.5, 90.0)]
    assert s.goal == s.path[-1]
    assert sorted((round(x, 9), round(y, 9)) for x, y in ob.corners()) == [
        (0.55, -0.15),
        (0.55, 0.15),
        (0.65, -0.15),
        (0.65, 0.15),
    ]
    head = "name: o\nduration: 5\n"
    cases = [
        (
            "obstacles:\n  - {kind: box, x: 0.6, y: 0, size_x: 0.1, size_y: 0.3, heigth: 1}\n",
            4,
            "unknown key 'heigth' in obstacles[0]",
        ),
        (
            "obstacles:\n  - {kind: cone, x: 0.6, y: 0, size_x: 0.1, size_y: 0.3}\n",
            4,
            "obstacles[0].kind: 'cone' is not one of box",
        ),
        (
            "obstacles:\n  - {kind: box, x: 0.6, y: 0, size_x: 0, size_y: 0.3}\n",
            4,
            "size_x: 0 is below the minimum",
        ),
        ("obstacles:\n  - {kind: box, x: 0.6, y: 0, size_x: 0.1}\n", 4, "needs size_y"),
        ("obstacles: []\n", 3, "obstacles is empty"),
        ("obstacles: {kind: box}\n", 3, "obstacles must be a list"),
        ("path:\n  - {x: 1.0}\n", 4, "path[0] needs y"),
        ("path:\n  - {x: 1.0, y: .inf}\n", 4, "not a finite number"),
    ]
    for text, line, words in cases:
        err = error_of(head + text)
        assert err.line == line and words in str(err), (text, str(err))
