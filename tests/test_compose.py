"""compose.yaml is valid Compose, designed as docs/design.md §8 says; the parser checks files."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import yaml

from ragno.cli import COMMANDS
from ragno.launch import compose
from ragno.launch.compose import ComposeError
from ragno.launch.interpolate import interpolate

REPO = Path(__file__).resolve().parent.parent
COMPOSE = REPO / "compose.yaml"
# CI keeps a copy of shared/ beside the clone; on the dev machines it is /work/shared.
SHARED = next(
    (
        p
        for p in (REPO.parent / "shared", Path("/work/shared"))
        if (p / "data" / "compose-spec.json").is_file()
    ),
    REPO.parent / "shared",
)
RAGNO = str(Path(sys.executable).with_name("ragno"))


@pytest.fixture(scope="module")
def clean_env():
    """The stack's defaults, whatever the developer's shell exports."""
    mp = pytest.MonkeyPatch()
    for var in (
        "RAGNO_ROBOT",
        "RAGNO_ZENOH_MODE",
        "RAGNO_ZENOH_CONNECT",
        "RAGNO_ZENOH_PORT",
        "RAGNO_ROUTER_LISTEN",
        "RAGNO_SERIAL_DEVICE",
        "RAGNO_LOG",
        "COMPOSE_PROFILES",
        "MUJOCO_GL",
        "RAGNO_SIM_CAMERA",
    ):
        mp.delenv(var, raising=False)
    yield mp
    mp.undo()


@pytest.fixture(scope="module")
def project(clean_env):
    return compose.load(COMPOSE)


def write(tmp_path: Path, text: str, name: str = "compose.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# -- the stack's compose.yaml ---------------------------------------------------------------


def test_compose_yaml_validates_against_the_compose_spec():
    schema_path = SHARED / "data" / "compose-spec.json"
    if not schema_path.is_file():
        pytest.fail(
            f"the Compose schema is missing: expected {schema_path} (shared/ is kept "
            f"beside the repository, at {REPO.parent / 'shared'})"
        )
    import jsonschema

    schema = json.loads(schema_path.read_text())
    jsonschema.Draft7Validator.check_schema(schema)
    errors = sorted(
        jsonschema.Draft7Validator(schema).iter_errors(yaml.safe_load(COMPOSE.read_text())),
        key=lambda e: list(e.absolute_path),
    )
    assert not errors, "\n".join(
        f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in errors
    )


def test_compose_yaml_passes_the_design_checks(project):
    assert project.warnings == []
    assert compose.lint(project, COMMANDS) == []


def test_default_is_the_sim_stack(project):
    plan = project.select()
    assert plan.profiles == ("sim",)
    assert list(plan.services) == ["router", "sim", "gait", "reflex", "planner"]
    assert plan.levels()[0] == ["router"]


@pytest.mark.parametrize("profiles, robot", [(["hardware"], "bridge"), (["hil"], "hil")])
def test_robot_profiles_swap_the_sim(project, profiles, robot):
    names = set(project.select(profiles).services)
    assert names == {"router", "gait", "reflex", "planner", robot}


def test_optional_services_come_with_their_profiles(project):
    names = set(project.select(["sim", "record", "vision", "viewer"]).services)
    assert {"recorder", "vision", "viewer", "sim"} <= names
    assert set(project.select(["*"]).services) == set(project.services)


def test_router_runs_zenohd_in_docker_and_ragno_router_locally(project):
    router = project.services["router"]
    assert router.compose_command[:2] == ["--listen", "tcp/0.0.0.0:7447"]
    assert router.argv == [RAGNO, "router", "--listen", "tcp/0.0.0.0:7447"]
    assert router.restart.policy == "unless-stopped"
    assert router.healthcheck is not None


def test_ragno_services_share_the_zenoh_environment_and_health_check(project):
    for name in ("sim", "hil", "gait", "reflex", "planner", "bridge", "vision", "recorder"):
        svc = project.services[name]
        assert svc.compose_command[0] == "ragno"
        assert svc.environment["RAGNO_ZENOH_MODE"] == "client"
        # Docker's `router` host name is this machine when the launcher runs it.
        assert svc.environment["RAGNO_ZENOH_CONNECT"] == "tcp/127.0.0.1:7447"
        assert svc.environment["RAGNO_ROBOT"] == "ragno1"
        assert svc.depends_on["router"].condition == "service_healthy"
        assert svc.healthcheck.argv == (RAGNO, "params", name, "--ping")
    for name in ("gait", "sim"):
        assert project.services[name].restart.policy in ("on-failure", "unless-stopped")


def test_environment_overrides_reach_the_services(clean_env):
    env = {
        "RAGNO_ROBOT": "r2",
        "RAGNO_SERIAL_DEVICE": "/dev/ttyUSB1",
        "RAGNO_ZENOH_CONNECT": "tcp/10.0.0.5:7447",
    }
    p = compose.load(COMPOSE, env)
    bridge = p.services["bridge"]
    assert bridge.environment["RAGNO_SERIAL_DEVICE"] == "/dev/ttyUSB1"
    assert bridge.environment["RAGNO_ROBOT"] == "r2"
    assert bridge.environment["RAGNO_ZENOH_CONNECT"] == "tcp/10.0.0.5:7447"
    assert (
        compose.load(COMPOSE).services["bridge"].environment["RAGNO_SERIAL_DEVICE"]
        == "/dev/rfcomm0"
    )
    port = compose.load(COMPOSE, {"RAGNO_ZENOH_PORT": "7500"})
    assert port.services["gait"].environment["RAGNO_ZENOH_CONNECT"] == "tcp/127.0.0.1:7500"
    assert port.services["router"].argv[-1] == "tcp/0.0.0.0:7500"


def test_dockerfile_and_dockerignore():
    docker = (REPO / "Dockerfile").read_text()
    assert "FROM python:3.11-slim-bookworm" in docker
    assert "requirements.txt" in docker
    ignored = (REPO / ".dockerignore").read_text().split()
    assert ".venv" in ignored and ".git" in ignored


# -- the parser --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, expected",
    [
        ("${A}", "1"),
        ("$A-x", "1-x"),
        ("${NOPE:-d}", "d"),
        ("${EMPTY:-d}", "d"),
        ("${EMPTY-d}", ""),
        ("${NOPE-d}", "d"),
        ("${A:+alt}", "alt"),
        ("${EMPTY:+alt}", ""),
        ("${EMPTY+alt}", "alt"),
        ("$$A", "$A"),
        ("${NOPE:-tcp/h:${A:-9}}", "tcp/h:1"),
        ("a $ b", "a $ b"),
    ],
)
def test_interpolation(text, expected):
    assert interpolate(text, {"A": "1", "EMPTY": ""}) == expected


def test_interpolation_errors():
    with pytest.raises(ComposeError, match="required variable X is missing a value: say so"):
        interpolate("${X:?say so}", {})
    with pytest.raises(ComposeError, match="unterminated"):
        interpolate("${X", {})
    unset: set[str] = set()
    interpolate("${Y} $Z", {}, unset=unset)
    assert unset == {"Y", "Z"}


def test_environment_lists_maps_and_env_files(tmp_path, monkeypatch):
    monkeypatch.setenv("FROM_HOST", "h")
    (tmp_path / "svc.env").write_text(
        "# comment\nexport A=file\nB='lit $X'\nC=\"q ${FROM_HOST}\"\n"
    )
    path = write(
        tmp_path,
        """
services:
  a:
    command: python -c pass
    env_file: [svc.env, {path: missing.env, required: false}]
    environment: [A=list, FROM_HOST, ABSENT]
  b:
    command: ["python", "-c", "pass"]
    environment: {X: 1, Y: true, FROM_HOST: null, Z: "tcp/a:7447,tcp/b:1", U: "http://a:80/x",
                  KEEP: "tcp/ab:1,tcp/a.example:2,a:3"}
""",
    )
    p = compose.load(path)
    assert p.services["a"].environment == {"A": "list", "B": "lit $X", "C": "q h", "FROM_HOST": "h"}
    assert p.services["a"].argv == [sys.executable, "-c", "pass"]
    assert p.services["b"].environment == {
        "X": "1",
        "Y": "true",
        "FROM_HOST": "h",
        "Z": "tcp/127.0.0.1:7447,tcp/127.0.0.1:1",
        "U": "http://127.0.0.1:80/x",
        "KEEP": "tcp/ab:1,tcp/a.example:2,a:3",
    }


def test_durations_restart_and_healthcheck_forms(tmp_path):
    path = write(
        tmp_path,
        """
services:
  a:
    command: [sleep, "1"]
    restart: on-failure:3
    stop_signal: SIGINT
    stop_grace_period: 1m30s
    healthcheck: {test: "exit 0", interval: 500ms, retries: 2}
  b:
    command: [sleep, "1"]
    restart: no
    healthcheck: {test: [NONE]}
""",
    )
    p = compose.load(path)
    a, b = p.services["a"], p.services["b"]
    assert (a.restart.policy, a.restart.max_retries) == ("on-failure", 3)
    assert a.restart.should_restart(1, 2) and not a.restart.should_restart(1, 3)
    assert not a.restart.should_restart(0, 0)
    assert a.stop_grace_period == 90.0 and a.stop_signal == 2
    assert a.healthcheck.argv == ("/bin/sh", "-c", "exit 0")
    assert (a.healthcheck.interval, a.healthcheck.retries, a.healthcheck.timeout) == (0.5, 2, 30.0)
    assert b.restart.policy == "no" and b.healthcheck is None


def test_overrides_replace_command_and_add_environment(tmp_path):
    path = write(
        tmp_path,
        """
services:
  a:
    command: [python, -c, pass]
    environment: {K: v}
    x-ragno-local: {environment: {L: w}}
""",
    )
    p = compose.load(path, overrides={"a": {"command": ["sleep", "5"], "environment": {"M": "x"}}})
    assert p.services["a"].argv == ["sleep", "5"]
    assert p.services["a"].environment == {"K": "v", "L": "w", "M": "x"}
    with pytest.raises(ComposeError, match="override for unknown service 'zz'"):
        compose.load(path, overrides={"zz": {}})


@pytest.mark.parametrize(
    "text, message",
    [
        ("services: {a: {command: x, depends_on: [b]}}", "'a' depends_on unknown service 'b'"),
        (
            "services: {a: {command: x, depends_on: [b]}, b: {command: x, depends_on: [c]},"
            " c: {command: x, depends_on: [a]}}",
            "depends_on cycle: a -> b -> c -> a",
        ),
        (
            "services: {a: {command: x, depends_on: {b: {condition: service_healthy}}},"
            " b: {command: x}}",
            "'b' has no healthcheck",
        ),
        ("services: {a: {command: x, profiles: ['-bad']}}", "profile name '-bad' is not valid"),
        ("services: {a: {command: x, restart: sometimes}}", "restart 'sometimes'"),
        ("services: {a: {image: 'eclipse/zenoh'}}", "no local equivalent"),
        ("services: {a: {build: .}}", "no command to run"),
        ("services: {a: {command: x, x-ragno-local: {ports: []}}}", "x-ragno-local may set only"),
        ("services: {a: {command: x, healthcheck: {test: [CURL, x]}}}", "healthcheck test"),
        ("services: {a: {command: x, env_file: nope.env}}", "env_file .*nope.env not found"),
        ("services: {a: {command: '${X:?needed}'}}", "required variable X"),
        ("services: [a]", "non-empty 'services' mapping"),
        ("services: {a: {command: x}\n", "not valid YAML"),
        (
            "x-ragno: {default_profiles: [sim]}\nservices: {a: {command: x}}",
            "default_profiles names 'sim'",
        ),
    ],
)
def test_bad_files_name_the_problem(tmp_path, text, message):
    with pytest.raises(ComposeError, match=message):
        compose.load(write(tmp_path, text))


def test_missing_file(tmp_path):
    with pytest.raises(ComposeError, match="not found"):
        compose.load(tmp_path / "nope.yaml")


def test_selection(tmp_path, monkeypatch):
    monkeypatch.delenv("COMPOSE_PROFILES", raising=False)
    path = write(
        tmp_path,
        """
x-ragno: {default_profiles: [one]}
services:
  base: {command: x}
  a: {command: x, profiles: [one], depends_on: [base]}
  b: {command: x, profiles: [two], depends_on: {a: {condition: service_started}}}
  c: {command: x, profiles: [two], depends_on: {a: {condition: service_started, required: false}}}
""",
    )
    p = compose.load(path)
    assert list(p.select().services) == ["base", "a"]
    assert list(p.select(["two"]).services) == ["base", "a", "b", "c"]  # b requires a
    assert list(p.select(services=["c"]).services) == ["base", "a", "c"]  # a: profile on
    assert list(p.select(["two"], services=["c"]).services) == ["c"]  # optional a: off
    assert p.select(["two"], services=["c"]).services["c"].depends_on == {}
    assert list(p.select(services=["b"], no_deps=True).services) == ["b"]
    assert list(p.select(["one,two"]).services) == ["base", "a", "b", "c"]
    monkeypatch.setenv("COMPOSE_PROFILES", "two")
    assert "b" in p.select().services
    with pytest.raises(ComposeError, match="unknown service 'zz'; known: base, a, b, c"):
        p.select(services=["zz"])
    with pytest.raises(ComposeError, match="no service has profile 'three'"):
        p.select(["three"])


def test_lint_flags_unknown_commands_and_disabled_dependencies(tmp_path):
    path = write(
        tmp_path,
        """
services:
  sim: {command: [ragno, sim], profiles: [sim]}
  gait: {build: ., command: [ragno, gait], depends_on: [sim]}
  odd: {build: ., command: [ragno, dance]}
  tool: {build: ., command: [bash, -c, x]}
""",
    )
    assert compose.lint(compose.load(path), COMMANDS) == [
        "gait: requires sim, which only runs with profiles ['sim']",
        "odd: runs `ragno dance`, not a ragno command",
        "tool: built from the Dockerfile but runs 'bash', not the ragno console script",
    ]
