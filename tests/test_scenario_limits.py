"""The scenario loader's bounds (issue 16): a huge file and a small file of nested aliases
are refused with a reason before they cost minutes and gigabytes; libyaml parses where it
is installed."""

from __future__ import annotations

import pytest
import yaml

from ragno import scenario
from ragno.scenario import MAX_FILE_BYTES, MAX_VALUES, ScenarioError, load_scenario, located

MINIMAL = "name: n\nterrain: {kind: flat}\nduration: 1.0\n"


def alias_bomb(levels: int = 6) -> str:
    """Each level an alias list of ten of the level below: 10**levels values in all."""
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    for k in range(1, levels + 1):
        refs = ", ".join([f"*a{k - 1}"] * 10)
        lines.append(f"a{k}: &a{k} [{refs}]")
    return "description:\n  " + "\n  ".join(lines) + "\n" + MINIMAL


def test_nested_aliases_are_refused(tmp_path):
    assert 10**6 > MAX_VALUES
    path = tmp_path / "bomb.yaml"
    path.write_text(alias_bomb())
    with pytest.raises(ScenarioError, match=f"more than {MAX_VALUES} values once its aliases"):
        load_scenario(path)


def test_a_file_too_large_is_refused_unread(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text(MINIMAL + "description: " + "x" * (MAX_FILE_BYTES + 1) + "\n")
    with pytest.raises(ScenarioError, match=f"a scenario is at most {MAX_FILE_BYTES} bytes"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match="at most"):
        scenario.parse_scenario(path.read_text(), "upload")


def test_a_few_aliases_still_work_and_name_their_lines(tmp_path):
    text = MINIMAL + "gait: &g {type: tripod}\ntimeline:\n  - {t: 1.0, gait: *g}\n"
    sc = scenario.parse_scenario(text)
    assert sc.gait.type == "tripod"
    with pytest.raises(ScenarioError, match=r"^<string>:3: .*duration"):
        scenario.parse_scenario("name: n\nterrain: {kind: flat}\nduration: -1\n")


def test_the_c_loader_is_used_where_installed():
    expected = yaml.CSafeLoader if yaml.__with_libyaml__ else yaml.SafeLoader
    assert located._LOADER is expected
