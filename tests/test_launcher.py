"""`ragno up` with real processes: SIGTERM stop, order, health gating, restarts, output, errors."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from local_stack import free_port

from ragno import cli
from ragno.launch.launcher import Stack, StackError

REPO = Path(__file__).resolve().parent.parent
RAGNO = str(Path(sys.executable).with_name("ragno"))

# A service: writes its pid (and its children's) to DIR/NAME.pids, says ready, runs.
SERVICE = r"""
import os, signal, subprocess, sys, time
name, piddir, mode = sys.argv[1], sys.argv[2], (sys.argv[3:] or [""])[0]
if mode == "ignore-term":
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
kids = []
if mode == "children":
    # One grandchild in the service's process group, one that leaves it (as shell jobs do).
    kids.append(subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]))
    kids.append(subprocess.Popen([sys.executable, "-c",
                                  "import os, time; os.setpgid(0, 0); time.sleep(60)"]))
tmp = os.path.join(piddir, name + ".tmp")
with open(tmp, "w") as f:
    f.write(" ".join(str(p) for p in [os.getpid()] + [k.pid for k in kids]))
os.rename(tmp, os.path.join(piddir, name + ".pids"))
print(f"{name} ready GREETING={os.environ.get('GREETING', '-')}", flush=True)
while True:
    time.sleep(0.05)
"""


@pytest.fixture
def svc(tmp_path) -> Path:
    path = tmp_path / "svc.py"
    path.write_text(SERVICE)
    return path


def compose_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "compose.yaml"
    path.write_text(text)
    return path


def gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")  # a zombie waiting for init counts as gone


def wait_until(pred, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def read_pids(tmp_path: Path, *names: str) -> list[int]:
    assert wait_until(lambda: all((tmp_path / f"{n}.pids").exists() for n in names)), (
        f"services {names} did not start"
    )
    return [int(p) for n in names for p in (tmp_path / f"{n}.pids").read_text().split()]


class Lines:
    """Collects (service, line) from a Stack."""

    def __init__(self):
        self.items: list[tuple[str, str]] = []

    def __call__(self, name: str, line: str) -> None:
        self.items.append((name, line))

    def events(self) -> list[str]:
        return [line for name, line in self.items if name == "up"]

    def of(self, name: str) -> list[str]:
        return [line for n, line in self.items if n == name]

    def index(self, event: str) -> int:
        return next(i for i, e in enumerate(self.events()) if e.startswith(event))


class UpProcess:
    """`ragno up` as a subprocess, its output collected; killed with its group at the end."""

    def __init__(self, *args: str, env: dict | None = None):
        self.proc = subprocess.Popen(
            [RAGNO, "up", "--no-color", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
            env={**os.environ, **(env or {})},
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def output(self) -> str:
        return "\n".join(self.lines)

    def close(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=5)


@pytest.fixture
def up():
    started: list[UpProcess] = []

    def start(*args: str, **kw) -> UpProcess:
        started.append(UpProcess(*args, **kw))
        return started[-1]

    yield start
    for p in started:
        p.close()


@pytest.fixture
def leftovers():
    """Pids to SIGKILL at teardown whatever happens (a failing test leaves nothing behind)."""
    pids: list[int] = []
    yield pids
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


# -- the command -----------------------------------------------------------------------------


def test_sigterm_stops_every_process_and_its_children(tmp_path, svc, up, leftovers, monkeypatch):
    monkeypatch.delenv("GREETING", raising=False)
    path = compose_file(
        tmp_path,
        f"""
services:
  a:
    command: [python, "{svc}", a, "{tmp_path}", children]
    environment: {{GREETING: "${{GREETING:-hello}}"}}
  stubborn:
    command: [python, "{svc}", stubborn, "{tmp_path}", ignore-term]
    stop_grace_period: 1s
""",
    )
    p = up("-f", str(path))
    pids = read_pids(tmp_path, "a", "stubborn")
    leftovers.extend(pids)
    assert len(pids) == 4
    assert wait_until(lambda: "stubborn | stubborn ready GREETING=-" in p.lines)
    assert wait_until(lambda: "a        | a ready GREETING=hello" in p.lines)  # aligned
    t0 = time.monotonic()
    p.proc.send_signal(signal.SIGTERM)
    assert p.proc.wait(timeout=8) == 0, p.output()
    assert time.monotonic() - t0 < 4.0
    assert wait_until(lambda: all(gone(pid) for pid in pids), 2.0), [
        pid for pid in pids if not gone(pid)
    ]
    out = p.output()
    assert "SIGTERM: stopping" in out
    assert "stubborn did not stop in 1 s: killing it" in out
    assert out.rstrip().endswith("stopped (exit code 0)")


def test_services_die_with_a_killed_launcher(tmp_path, svc, up, leftovers):
    path = compose_file(
        tmp_path, f"services:\n  a: {{command: [python, '{svc}', a, '{tmp_path}']}}\n"
    )
    p = up("-f", str(path))
    [pid] = read_pids(tmp_path, "a")
    leftovers.append(pid)
    os.kill(p.proc.pid, signal.SIGKILL)
    assert wait_until(lambda: gone(pid), 3.0)


def test_exit_code_of_a_service_that_fails_without_restart(tmp_path, up):
    path = compose_file(
        tmp_path,
        """
services:
  once: {command: [python, -c, "print('bye'); raise SystemExit(4)"], restart: "no"}
  fine: {command: [python, -c, "print('ok')"]}
""",
    )
    p = up("-f", str(path))
    assert p.proc.wait(timeout=10) == 4
    out = p.output()
    assert "once exited with code 4" in out and "fine exited with code 0" in out
    assert "once | bye" in out


def test_dry_run_prints_the_plan_for_the_selected_profiles(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("COMPOSE_PROFILES", raising=False)
    path = compose_file(
        tmp_path,
        """
x-ragno: {default_profiles: [sim]}
services:
  router: {command: [ragno, router], x-ragno-local: {command: [python, -c, pass]}}
  sim: {command: [ragno, sim], profiles: [sim], depends_on: [router],
        environment: {RAGNO_ZENOH_CONNECT: "tcp/router:7447"}}
  bridge: {command: [ragno, bridge], profiles: [hardware], depends_on: [router]}
  rec: {command: [ragno, record], profiles: [record], depends_on: [router]}
""",
    )

    def plan(*args: str) -> dict:
        assert cli.main(["up", "-f", str(path), "--dry-run", *args]) == 0
        return yaml.safe_load(capsys.readouterr().out)

    default = plan()
    assert default["start_order"] == ["router", "sim"]
    assert default["services"]["router"]["command"] == [sys.executable, "-c", "pass"]
    assert default["services"]["sim"]["command"] == [RAGNO, "sim"]
    assert default["services"]["sim"]["environment"]["RAGNO_ZENOH_CONNECT"] == "tcp/127.0.0.1:7447"
    assert plan("--profile", "hardware")["start_order"] == ["router", "bridge"]
    assert plan("-p", "sim", "-p", "record")["start_order"] == ["router", "sim", "rec"]
    assert plan("--services", "rec")["start_order"] == ["router", "rec"]
    assert plan("rec", "--no-deps")["start_order"] == ["rec"]


@pytest.mark.parametrize(
    "text, args, message",
    [
        (None, [], "compose file .*missing.yaml not found"),
        (
            "services: {a: {command: x, depends_on: [b]}, b: {command: x, depends_on: [a]}}",
            [],
            "depends_on cycle: a -> b -> a",
        ),
        ("services: {a: {command: x}}", ["--services", "a,zz"], "unknown service 'zz'; known: a"),
        ("services: {a: {command: x}}", ["-p", "nope"], "no service has profile 'nope'"),
        (
            "services: {a: {command: x, depends_on: [ghost]}}",
            [],
            "depends_on unknown service 'ghost'",
        ),
    ],
)
def test_bad_files_are_clear_errors(tmp_path, capsys, text, args, message):
    path = compose_file(tmp_path, text) if text else tmp_path / "missing.yaml"
    assert cli.main(["up", "-f", str(path), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ragno up: ")
    import re

    assert re.search(message, err), err


# -- the Python API ----------------------------------------------------------------------------


def test_depends_on_order_and_health_gating(tmp_path):
    ready = tmp_path / "ready"
    path = compose_file(
        tmp_path,
        f"""
services:
  init:
    command: [python, -c, "import time; time.sleep(0.2); print('init done')"]
  db:
    command: [python, -c, "import time, pathlib; time.sleep(0.6);
      pathlib.Path('{ready}').touch(); time.sleep(60)"]
    depends_on: {{init: {{condition: service_completed_successfully}}}}
    healthcheck:
      test: [CMD, python, -c, "import os, sys; sys.exit(not os.path.exists('{ready}'))"]
      interval: 100ms
      start_period: 10s
      start_interval: 100ms
  app:
    command: [python, -c, "import os, time;
      print('db ready:', os.path.exists('{ready}'), flush=True); time.sleep(60)"]
    depends_on: {{db: {{condition: service_healthy}}, init: {{condition: service_started}}}}
""",
    )
    lines = Lines()
    with Stack(path, out=lines) as stack:
        assert stack.status() == {"init": "exited", "db": "running (healthy)", "app": "running"}
        assert wait_until(lambda: lines.of("app"), 5.0)
        pids = [stack.pid("db"), stack.pid("app")]
    assert lines.of("app") == ["db ready: True"]
    assert (
        lines.index("init exited with code 0")
        < lines.index("db started")
        < lines.index("db is healthy")
        < lines.index("app started")
    )
    assert stack.exit_code == 0
    assert all(gone(pid) for pid in pids)


def test_unhealthy_dependency_stops_the_start(tmp_path):
    path = compose_file(
        tmp_path,
        """
services:
  db:
    command: [python, -c, "import time; print('db up', flush=True); time.sleep(60)"]
    healthcheck: {test: "echo not yet; exit 1", interval: 100ms, retries: 2, timeout: 2s}
  app:
    command: [python, -c, "import time; time.sleep(60)"]
    depends_on: {db: {condition: service_healthy}}
""",
    )
    lines = Lines()
    stack = Stack(path, out=lines)
    with pytest.raises(
        StackError, match=r"service app not started: its dependency db is unhealthy"
    ):
        stack.start(timeout=10)
    assert "db is unhealthy: not yet" in lines.events()
    assert not any(e.startswith("app started") for e in lines.events())
    assert stack.status()["db"] == "stopped"
    assert stack.exit_code == 1


def test_restart_on_failure_gives_up_after_max(tmp_path):
    path = compose_file(
        tmp_path,
        """
services:
  crash: {command: [python, -c, "print('boom'); raise SystemExit(3)"], restart: "on-failure:2"}
  steady: {command: [python, -c, "import time; time.sleep(60)"], restart: on-failure}
""",
    )
    lines = Lines()
    stack = Stack(path, out=lines, backoff=(0.1, 1.0)).start(wait=False)
    try:
        assert wait_until(lambda: stack.status()["crash"] == "failed", 10.0), stack.status()
        assert stack.status()["steady"] == "running"
    finally:
        rc = stack.stop()
    assert rc == 3
    assert lines.of("crash") == ["boom"] * 3
    events = lines.events()
    assert "crash restarting in 0.1 s (restart 1/2, on-failure:2)" in events
    assert "crash restarting in 0.2 s (restart 2/2, on-failure:2)" in events
    assert "crash exited with code 3; gave up after 2 restarts (on-failure:2)" in events
    assert stack.tail("crash")[-1] == "boom"


def test_restart_always_restarts_a_clean_exit_and_output_is_prefixed(tmp_path):
    path = compose_file(
        tmp_path,
        """
services:
  tick: {command: [python, -c, "print('tick')"], restart: always}
  a-long-name:
    command: [python, -c, "import sys, time; print('to stderr', file=sys.stderr); time.sleep(60)"]
""",
    )
    out = io.StringIO()
    stack = Stack(path, out=out, color=True, backoff=(0.05, 0.1)).start()
    try:
        assert wait_until(lambda: out.getvalue().count("tick\n") >= 3, 5.0)
        assert wait_until(lambda: "to stderr" in out.getvalue(), 5.0)
    finally:
        assert stack.stop() == 0
    text = out.getvalue()
    assert "\033[1mup          | \033[0mtick started" in text
    assert "| \033[0mto stderr\n" in text and "a-long-name | " in text
    plain = Stack(path, out=io.StringIO(), color=False)
    assert plain._color is False


def test_overrides_and_env_reach_the_process(tmp_path):
    path = compose_file(
        tmp_path,
        """
services:
  show:
    command: [python, -c, "print('never')"]
    environment: {ROBOT: "${RAGNO_ROBOT:-ragno1}", FIXED: from-compose}
""",
    )
    lines = Lines()
    script = "import os; print(os.environ['ROBOT'], os.environ['FIXED'], os.environ['EXTRA'])"
    with Stack(
        path,
        env={"RAGNO_ROBOT": "exp42"},
        out=lines,
        overrides={"show": {"command": ["python", "-c", script], "environment": {"EXTRA": "x"}}},
    ) as stack:
        assert wait_until(lambda: stack.status()["show"] == "exited", 5.0)
    assert lines.of("show") == ["exp42 from-compose x"]


# -- with the real router -------------------------------------------------------------------------

CLIENT = r"""
import json, os, zenoh
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([os.environ["RAGNO_ZENOH_CONNECT"]]))
conf.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(conf)
try:
    print("connected", os.environ["RAGNO_ZENOH_CONNECT"], flush=True)
finally:
    session.close()
"""


def test_client_reaches_the_router_by_its_service_name(tmp_path):
    port = free_port()
    (tmp_path / "client.py").write_text(CLIENT)
    path = compose_file(
        tmp_path,
        f"""
services:
  router:
    command: [ragno, router, --no-multicast, --listen, "tcp/127.0.0.1:{port}"]
    healthcheck:
      test: [CMD, python, -c, "import socket;
        socket.create_connection(('127.0.0.1', {port}), 1).close()"]
      interval: 1s
      start_period: 10s
      start_interval: 100ms
  client:
    command: [python, "{tmp_path / "client.py"}"]
    environment: {{RAGNO_ZENOH_CONNECT: "tcp/router:{port}"}}
    depends_on: {{router: {{condition: service_healthy}}}}
""",
    )
    lines = Lines()
    with Stack(path, out=lines) as stack:
        assert wait_until(lambda: stack.status()["client"] in ("exited", "failed"), 10.0)
    assert f"connected tcp/127.0.0.1:{port}" in lines.of("client"), lines.items
    assert "client exited with code 0" in lines.events()
    assert stack.exit_code == 0


def test_the_stacks_router_runs_locally(tmp_path):
    port = free_port()
    env = {"RAGNO_ZENOH_PORT": str(port), "RAGNO_ROUTER_LISTEN": f"tcp/127.0.0.1:{port}"}
    lines = Lines()
    with Stack(REPO / "compose.yaml", services=["router"], env=env, out=lines) as stack:
        assert stack.status() == {"router": "running (healthy)"}
        pid = stack.pid("router")
    assert stack.exit_code == 0
    assert gone(pid)
