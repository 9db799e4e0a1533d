"""Read compose.yaml into a checked plan of local processes: interpolation, env, selection, order.

`load(path)` gives a `Project` (every service, normalised for a local run); a bad file
is a `ComposeError` whose message names the file, the service and the problem.
`Project.select(profiles, services)` gives a `Plan`: the services to run, dependencies
included, in start order. `ragno.launch.launcher` runs a plan; `lint(project)` holds the checks
that the project's own compose.yaml must pass (tests/test_compose.py).

Local-run rules (docs/launching.md):
- `x-ragno-local:` in a service overrides `command`, `entrypoint`, `healthcheck`,
  `working_dir` and adds `environment` when the service runs as a local process
  (e.g. the router: `eclipse/zenoh` in Docker, `ragno router` locally).
- Top-level `x-ragno: {default_profiles: [...]}` are the profiles active when neither
  `--profile` nor COMPOSE_PROFILES names any.
- `ragno` and `python` as the program resolve to this interpreter's venv; Zenoh
  endpoints naming a service (`tcp/router:7447`) resolve to 127.0.0.1.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from ragno.launch.interpolate import ComposeError, interpolate_tree, read_env_file

CONDITIONS = ("service_started", "service_healthy", "service_completed_successfully")
LOCAL_KEYS = ("command", "entrypoint", "healthcheck", "working_dir", "environment")
_SERVICE_NAME = re.compile(r"^[a-zA-Z0-9._-]+$")
_PROFILE_NAME = re.compile(r"^[a-zA-Z0-9][a-zA-Z0-9_.-]*$")
_DURATION = re.compile(r"(\d+(?:\.\d*)?|\.\d+)(ns|us|µs|ms|s|m|h)")
_UNIT = {"ns": 1e-9, "us": 1e-6, "µs": 1e-6, "ms": 1e-3, "s": 1.0, "m": 60.0, "h": 3600.0}


# -- the normalised model --------------------------------------------------------------------


@dataclass(frozen=True)
class Dependency:
    condition: str = "service_started"
    required: bool = True


@dataclass(frozen=True)
class Restart:
    """A restart policy: no, always, unless-stopped, on-failure[:max] (0/None: no limit)."""

    policy: str = "no"
    max_retries: int | None = None

    def should_restart(self, code: int, restarts_so_far: int) -> bool:
        if self.policy in ("always", "unless-stopped"):
            return True
        if self.policy == "on-failure" and code != 0:
            return not self.max_retries or restarts_so_far < self.max_retries
        return False

    def __str__(self) -> str:
        return f"{self.policy}:{self.max_retries}" if self.max_retries else self.policy


@dataclass(frozen=True)
class Healthcheck:
    argv: tuple[str, ...]
    interval: float = 30.0  # Compose's defaults
    timeout: float = 30.0
    retries: int = 3
    start_period: float = 0.0
    start_interval: float = 5.0


@dataclass
class Service:
    name: str
    argv: list[str]  # resolved for a local run
    environment: dict[str, str]  # what the compose file sets (not the host's)
    depends_on: dict[str, Dependency] = field(default_factory=dict)
    restart: Restart = field(default_factory=Restart)
    healthcheck: Healthcheck | None = None
    profiles: tuple[str, ...] = ()
    stop_signal: int = signal.SIGTERM
    stop_grace_period: float | None = None
    working_dir: Path = Path(".")
    compose_command: list[str] = field(default_factory=list)  # what Docker would run
    has_build: bool = False

    def enabled_by(self, profiles: Iterable[str]) -> bool:
        profiles = set(profiles)
        return not self.profiles or "*" in profiles or bool(profiles & set(self.profiles))


@dataclass
class Plan:
    """The services to run, in start order; their depends_on only names planned services."""

    file: Path
    profiles: tuple[str, ...]
    services: dict[str, Service]

    def levels(self) -> list[list[str]]:
        """Services grouped by dependency depth: level 0 needs nothing, stop runs backwards."""
        depth: dict[str, int] = {}
        for name, svc in self.services.items():  # already in topological order
            depth[name] = 1 + max((depth[d] for d in svc.depends_on), default=-1)
        return [
            [n for n in self.services if depth[n] == lv]
            for lv in range(max(depth.values(), default=-1) + 1)
        ]

    def describe(self) -> dict[str, Any]:
        """The resolved plan as plain data (what `ragno up --dry-run` prints)."""
        out: dict[str, Any] = {
            "file": str(self.file),
            "profiles": list(self.profiles),
            "start_order": list(self.services),
            "services": {},
        }
        for name, s in self.services.items():
            d: dict[str, Any] = {"command": s.argv, "working_dir": str(s.working_dir)}
            if s.environment:
                d["environment"] = dict(s.environment)
            if s.depends_on:
                d["depends_on"] = {k: v.condition for k, v in s.depends_on.items()}
            d["restart"] = str(s.restart)
            if s.healthcheck:
                h = s.healthcheck
                d["healthcheck"] = {
                    "test": list(h.argv),
                    "interval": h.interval,
                    "timeout": h.timeout,
                    "retries": h.retries,
                    "start_period": h.start_period,
                    "start_interval": h.start_interval,
                }
            if s.profiles:
                d["profiles"] = list(s.profiles)
            out["services"][name] = d
        return out


@dataclass
class Project:
    file: Path
    services: dict[str, Service]  # in file order
    default_profiles: tuple[str, ...] = ()
    warnings: list[str] = field(default_factory=list)

    @property
    def known_profiles(self) -> set[str]:
        return {p for s in self.services.values() for p in s.profiles}

    def select(
        self,
        profiles: Iterable[str] | None = None,
        services: Iterable[str] | None = None,
        no_deps: bool = False,
    ) -> Plan:
        """Compose semantics: services enabled by the active profiles (or the named ones),
        plus their dependencies (required ones even from inactive profiles)."""
        active = _split(profiles or [])
        if not active:
            active = _split([os.environ.get("COMPOSE_PROFILES", "")]) or list(self.default_profiles)
        for p in active:
            if p != "*" and p not in self.known_profiles:
                raise ComposeError(
                    f"{self.file}: no service has profile {p!r}; known profiles: "
                    f"{', '.join(sorted(self.known_profiles)) or 'none'}"
                )
        wanted = _split(services or [])
        for name in wanted:
            if name not in self.services:
                raise ComposeError(
                    f"{self.file}: unknown service {name!r}; known: {', '.join(self.services)}"
                )
        targets = wanted or [n for n, s in self.services.items() if s.enabled_by(active)]
        if not targets:
            raise ComposeError(f"{self.file}: no service is enabled by profiles {active}")
        chosen, todo = set(targets), list(targets)
        while todo and not no_deps:
            for dep, spec in self.services[todo.pop()].depends_on.items():
                if dep not in chosen and (spec.required or self.services[dep].enabled_by(active)):
                    chosen.add(dep)
                    todo.append(dep)
        planned: dict[str, Service] = {}
        for name in topological_order(self.services):
            if name in chosen:
                svc = self.services[name]
                deps = {d: c for d, c in svc.depends_on.items() if d in chosen}
                planned[name] = replace(svc, depends_on=deps)
        return Plan(self.file, tuple(active), planned)


def _split(items: Iterable[str]) -> list[str]:
    out: list[str] = []
    for item in items:
        out += [p.strip() for p in str(item).split(",") if p.strip() and p.strip() not in out]
    return out


def topological_order(services: Mapping[str, Service]) -> list[str]:
    """Names in dependency order (file order among equals); a cycle is a ComposeError."""
    order: list[str] = []
    state: dict[str, int] = {}  # 1 visiting, 2 done

    def visit(name: str, path: list[str]) -> None:
        if state.get(name) == 2:
            return
        if state.get(name) == 1:
            cycle = path[path.index(name) :] + [name]
            raise ComposeError(f"depends_on cycle: {' -> '.join(cycle)}")
        state[name] = 1
        for dep in services[name].depends_on:
            visit(dep, path + [name])
        state[name] = 2
        order.append(name)

    for name in services:
        visit(name, [])
    return order


# -- loading ---------------------------------------------------------------------------------


def duration(value: Any, where: str) -> float:
    """Seconds from a Compose duration ('1m30s', '500ms', '2s') or a number."""
    if isinstance(value, bool):
        raise ComposeError(f"{where}: expected a duration like '2s', got {value!r}")
    if isinstance(value, int | float):
        return float(value)
    text = str(value).strip()
    if not text or _DURATION.sub("", text) != "":
        raise ComposeError(f"{where}: expected a duration like '2s' or '1m30s', got {value!r}")
    return sum(float(n) * _UNIT[u] for n, u in _DURATION.findall(text))


def local_program(name: str) -> list[str]:
    """What runs `name` here: the venv's `ragno` console script, this Python for `python`."""
    if name == "ragno":
        script = Path(sys.executable).with_name("ragno")
        return [str(script)] if script.exists() else [sys.executable, "-m", "ragno.cli"]
    if re.fullmatch(r"python(3(\.\d+)?)?", name):
        return [sys.executable]
    return [name]


def load(
    path: str | os.PathLike,
    env: Mapping[str, str] | None = None,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> Project:
    """Parse, interpolate, normalise and check a compose file. `env` overrides os.environ;
    `overrides` maps a service to keys merged into its x-ragno-local (not interpolated)."""
    path = Path(path).absolute()
    raw = _read_yaml(path)
    project_dir = path.resolve().parent
    dotenv = project_dir / ".env"
    # Compose: the shell's environment wins over .env, which only feeds interpolation.
    interp = {**(read_env_file(dotenv) if dotenv.is_file() else {}), **os.environ, **(env or {})}
    unset: set[str] = set()
    raw = interpolate_tree(raw, interp, path.name, unset)
    for name, over in (overrides or {}).items():
        _apply_override(raw, name, over, interp, path)
    ext = raw.get("x-ragno") or {}
    if not isinstance(ext, dict):
        raise ComposeError(f"{path}: x-ragno must be a mapping")
    names = list(raw["services"])
    services = {n: _service(n, raw["services"][n], project_dir, interp, names, path) for n in names}
    _check_dependencies(services, path)
    defaults = tuple(_strings(ext.get("default_profiles", []), f"{path}: x-ragno.default_profiles"))
    project = Project(path, services, defaults)
    for p in defaults:
        if p not in project.known_profiles:
            raise ComposeError(
                f"{path}: x-ragno.default_profiles names {p!r}, which no service has"
            )
    project.warnings = [f"variable {v} is not set; using an empty string" for v in sorted(unset)]
    return project


def _read_yaml(path: Path) -> dict:
    """The file's YAML: a mapping with a non-empty `services` mapping, else ComposeError."""
    if not path.is_file():
        raise ComposeError(f"compose file {path} not found")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ComposeError(f"{path}: not valid YAML: {exc}") from None
    if (
        not isinstance(raw, dict)
        or not isinstance(raw.get("services"), dict)
        or not raw["services"]
    ):
        raise ComposeError(f"{path}: expected a mapping with a non-empty 'services' mapping")
    return raw


def _apply_override(raw: dict, name: str, over: Mapping, interp: Mapping[str, str], path: Path):
    """Merge `over` into service `name`'s x-ragno-local (environments merged key by key)."""
    if name not in raw["services"] or not isinstance(raw["services"][name], dict):
        raise ComposeError(f"{path}: override for unknown service {name!r}")
    local = dict(raw["services"][name].get("x-ragno-local") or {})
    if "environment" in over:
        over = {
            **over,
            "environment": {
                **_environment(local.get("environment"), f"{name} x-ragno-local", interp),
                **_environment(over["environment"], f"{name} override", interp),
            },
        }
    raw["services"][name] = {**raw["services"][name], "x-ragno-local": {**local, **over}}


def _check_dependencies(services: dict[str, Service], path: Path) -> None:
    """Every dependency exists, a healthy one has a healthcheck, and there is no cycle."""
    for name, svc in services.items():
        for dep, spec in svc.depends_on.items():
            if dep not in services:
                raise ComposeError(f"{path}: service {name!r} depends_on unknown service {dep!r}")
            if spec.condition == "service_healthy" and services[dep].healthcheck is None:
                raise ComposeError(
                    f"{path}: service {name!r} waits for {dep!r} to be healthy, "
                    f"but {dep!r} has no healthcheck"
                )
    try:
        topological_order(services)
    except ComposeError as exc:
        raise ComposeError(f"{path}: {exc}") from None


def _strings(value: Any, where: str) -> list[str]:
    if isinstance(value, str):
        return [value]
    if not isinstance(value, list) or not all(isinstance(v, str | int | float) for v in value):
        raise ComposeError(f"{where}: expected a list of strings")
    return [str(v) for v in value]


def _argv(value: Any, where: str) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        return shlex.split(value)
    return _strings(value, where)


def _environment(value: Any, where: str, host: Mapping[str, str]) -> dict[str, str]:
    """A list (`K=V`, or `K` to pass the host's value) or a map (null passes the host's)."""
    out: dict[str, str] = {}
    if value is None:
        return out
    if isinstance(value, list):
        items = []
        for item in value:
            k, sep, v = str(item).partition("=")
            items.append((k, v if sep else None))
    elif isinstance(value, dict):
        items = list(value.items())
    else:
        raise ComposeError(f"{where}: expected a list or a mapping")
    for k, v in items:
        if v is None:
            if k in host:
                out[str(k)] = host[k]
        elif isinstance(v, bool):
            out[str(k)] = "true" if v else "false"
        else:
            out[str(k)] = str(v)
    return out


def _service(
    name: str, raw: Any, project_dir: Path, interp: Mapping[str, str], names: list[str], path: Path
) -> Service:
    where = f"{path}: service {name!r}"
    local = _local_overrides(name, raw, where)
    eff = {**raw, **{k: v for k, v in local.items() if k != "environment"}}
    compose_argv = _command(raw, where)
    argv = _command(eff, where)
    if not argv:
        raise ComposeError(f"{where}: no command to run (give it `command:`)")
    rewrite = _endpoint_rewriter(names + [str(raw["hostname"])] if raw.get("hostname") else names)
    environment = _service_environment(raw, local, project_dir, interp, where)
    depends = _depends_on(name, raw.get("depends_on") or {}, where)
    profiles = _profiles(raw, where)
    workdir = project_dir
    if local.get("working_dir"):
        workdir = (project_dir / str(local["working_dir"])).resolve()
    return Service(
        name=name,
        argv=[rewrite(a) for a in local_program(argv[0]) + argv[1:]],
        environment={k: rewrite(v) for k, v in environment.items()},
        depends_on=depends,
        restart=_restart(raw.get("restart"), where),
        healthcheck=_healthcheck(eff.get("healthcheck"), where, rewrite),
        profiles=profiles,
        stop_signal=_signal(raw.get("stop_signal", "SIGTERM"), where),
        stop_grace_period=(
            duration(raw["stop_grace_period"], f"{where}.stop_grace_period")
            if "stop_grace_period" in raw
            else None
        ),
        working_dir=workdir,
        compose_command=compose_argv,
        has_build="build" in raw,
    )


def _local_overrides(name: str, raw: Any, where: str) -> dict:
    """The service's x-ragno-local block, once its name and shape are checked."""
    if not _SERVICE_NAME.match(name):
        raise ComposeError(f"{where}: a service name may use only letters, digits, '.', '_', '-'")
    if not isinstance(raw, dict):
        raise ComposeError(f"{where}: expected a mapping")
    local = raw.get("x-ragno-local") or {}
    if not isinstance(local, dict) or set(local) - set(LOCAL_KEYS):
        raise ComposeError(f"{where}: x-ragno-local may set only {', '.join(LOCAL_KEYS)}")
    if "image" in raw and "build" not in raw and not ({"command", "entrypoint"} & set(local)):
        raise ComposeError(
            f"{where}: runs image {raw['image']!r}, which has no local "
            "equivalent; say what runs here with x-ragno-local: {command: [...]}"
        )
    return local


def _command(svc: Mapping, where: str) -> list[str]:
    """entrypoint + command of a service mapping."""
    entrypoint = _argv(svc.get("entrypoint"), f"{where}.entrypoint")
    return entrypoint + _argv(svc.get("command"), f"{where}.command")


def _service_environment(
    raw: dict, local: dict, project_dir: Path, interp: Mapping[str, str], where: str
) -> dict[str, str]:
    """env_file entries, then `environment`, then x-ragno-local's environment."""
    environment: dict[str, str] = {}
    env_files = raw.get("env_file") or []
    for item in [env_files] if isinstance(env_files, str | dict) else env_files:
        spec = item if isinstance(item, dict) else {"path": item}
        file = project_dir / str(spec.get("path", ""))
        if not file.is_file():
            if spec.get("required", True):
                raise ComposeError(f"{where}: env_file {file} not found")
            continue
        environment.update(read_env_file(file, interp))
    environment.update(_environment(raw.get("environment"), f"{where}.environment", interp))
    environment.update(_environment(local.get("environment"), f"{where}.x-ragno-local", interp))
    return environment


def _depends_on(name: str, deps_raw: Any, where: str) -> dict[str, Dependency]:
    """depends_on in its list or mapping form, conditions checked."""
    if isinstance(deps_raw, list):
        depends = {str(d): Dependency() for d in deps_raw}
    elif isinstance(deps_raw, dict):
        depends = {}
        for d, spec in deps_raw.items():
            spec = spec or {}
            cond = spec.get("condition", "service_started")
            if cond not in CONDITIONS:
                raise ComposeError(
                    f"{where}: depends_on {d}: condition {cond!r} is not one of "
                    f"{', '.join(CONDITIONS)}"
                )
            depends[str(d)] = Dependency(cond, bool(spec.get("required", True)))
    else:
        raise ComposeError(f"{where}: depends_on must be a list or a mapping")
    if name in depends:
        raise ComposeError(f"{where}: depends on itself")
    return depends


def _profiles(raw: dict, where: str) -> tuple[str, ...]:
    profiles = tuple(_strings(raw.get("profiles", []), f"{where}.profiles"))
    for p in profiles:
        if not _PROFILE_NAME.match(p):
            raise ComposeError(f"{where}: profile name {p!r} is not valid")
    return profiles


def _endpoint_rewriter(hosts: list[str]):
    """`tcp/router:7447` -> `tcp/127.0.0.1:7447` (and `http://router:80` alike) for every
    service host name: locally every service is on this machine, where Docker's service DNS
    names do not exist."""
    alt = "|".join(re.escape(h) for h in sorted(set(hosts), key=len, reverse=True))
    # Zenoh locators (tcp/router:7447) and URLs (http://router:8000).
    pattern = re.compile(rf"\b([a-z][a-z0-9+-]*:?/{{1,2}})({alt}):(\d+)\b")
    return lambda s: pattern.sub(r"\g<1>127.0.0.1:\3", s)


def _restart(value: Any, where: str) -> Restart:
    if value is None or value is False:  # YAML 1.1 reads an unquoted `no` as false
        return Restart("no")
    text = str(value)
    policy, _, count = text.partition(":")
    if policy in ("no", "always", "unless-stopped") and not count:
        return Restart(policy)
    if policy == "on-failure" and (not count or count.isdigit()):
        return Restart("on-failure", int(count) if count else None)
    raise ComposeError(
        f"{where}: restart {text!r} is not one of no, always, unless-stopped, on-failure[:max]"
    )


def _healthcheck(raw: Any, where: str, rewrite) -> Healthcheck | None:
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise ComposeError(f"{where}: healthcheck must be a mapping")
    if raw.get("disable") in (True, "true"):
        return None
    test = raw.get("test")
    if isinstance(test, str):
        argv = ["/bin/sh", "-c", test]
    elif isinstance(test, list) and test and test[0] == "NONE":
        return None
    elif isinstance(test, list) and len(test) >= 2 and test[0] == "CMD":
        argv = local_program(str(test[1])) + [str(a) for a in test[2:]]
    elif isinstance(test, list) and len(test) == 2 and test[0] == "CMD-SHELL":
        argv = ["/bin/sh", "-c", str(test[1])]
    else:
        raise ComposeError(
            f"{where}: healthcheck test must be a string, [CMD, ...], "
            f"[CMD-SHELL, cmd] or [NONE]; got {test!r}"
        )

    def dur(key: str, default: float) -> float:
        return duration(raw[key], f"{where}.healthcheck.{key}") if key in raw else default

    interval = dur("interval", 30.0)
    try:
        retries = int(raw.get("retries", 3))
    except (TypeError, ValueError):
        raise ComposeError(f"{where}: healthcheck retries must be a number") from None
    return Healthcheck(
        tuple(rewrite(a) for a in argv),
        interval,
        dur("timeout", 30.0),
        max(retries, 1),
        dur("start_period", 0.0),
        dur("start_interval", 5.0),
    )


def _signal(value: Any, where: str) -> int:
    text = str(value).upper()
    try:
        if text.isdigit():
            return signal.Signals(int(text))
        return signal.Signals[text if text.startswith("SIG") else f"SIG{text}"]
    except (KeyError, ValueError):
        raise ComposeError(f"{where}: stop_signal {value!r} is not a signal") from None


def lint(project: Project, commands: Iterable[str]) -> list[str]:
    """Design checks for the stack's own compose.yaml; each problem as one sentence."""
    commands = set(commands)
    problems = []
    for name, svc in project.services.items():
        runs = [svc.argv]
        if svc.has_build and svc.compose_command[1:] != svc.argv[1:]:
            runs.append(svc.compose_command)
        for argv in runs:
            if Path(argv[0]).name == "ragno" or argv[:3] == [sys.executable, "-m", "ragno.cli"]:
                sub = argv[3] if argv[0] == sys.executable else (argv[1] if len(argv) > 1 else "")
                if sub not in commands:
                    problems.append(f"{name}: runs `ragno {sub}`, not a ragno command")
            elif svc.has_build:
                problems.append(
                    f"{name}: built from the Dockerfile but runs {argv[0]!r}, "
                    "not the ragno console script"
                )
        for dep, spec in svc.depends_on.items():
            other = project.services[dep]
            # Compose refuses to start a service whose required dependency is disabled.
            if (
                spec.required
                and other.profiles
                and not (svc.profiles and set(svc.profiles) <= set(other.profiles))
            ):
                problems.append(
                    f"{name}: requires {dep}, which only runs with profiles {list(other.profiles)}"
                )
    return problems
