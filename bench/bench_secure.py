"""Secure mode's cost: lockstep real-time factor and gait->sim command latency, TLS vs plain.

    ragno bench secure [--json] [--duration S] [--commands N]

Both halves run in the same run on plain TCP and in secure mode (mutual TLS, the router's
access control from schemas/keys.yaml and its denial log on; and once more with the
denial log off, RAGNO_DENIAL_LOG=0), alternating for `--rounds` rounds; the medians and
the ratio secure / plain are printed:

- lockstep: `ragno run --lockstep` of a tripod walk (router, gait and sim as processes,
  the runner as the `run` role): the sim's measured real-time factor and the wall time;
- real time: the command path gait -> router -> sim. A process with the gait's
  certificate puts JointCommand messages (18 references, 6 leg modes, the registry's
  `command` QoS) at the control rate to a process with the sim's certificate, through
  the router; one-way latency from the send time each message carries (CLOCK_MONOTONIC
  is one clock for every process of the machine), p50 and p99.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ragno.experiment.runner import run_scenario  # noqa: E402
from ragno.launch.router import DENIAL_LOG_ENV  # noqa: E402
from ragno.runtime import secure  # noqa: E402
from ragno.scenario import parse_scenario  # noqa: E402

WALK = """name: bench-secure
description: tripod walk for the secure-mode benchmark
terrain: {{kind: flat}}
gait: {{type: tripod}}
timeline:
  - {{t: 0.2, velocity: {{vx: 0.1}}}}
duration: {duration}
"""
RATE_HZ = 50.0  # the control rate: one JointCommand a tick
WARMUP = 50  # commands before the measured ones (connections, caches)
READY_S = 1.0  # for the router to propagate the subscriber before the first put
# (name, secure, the router's denial log): plain TCP; TLS + access control as shipped;
# the same without the denial log, to tell its cost from TLS's.
MODES = (("plain", False, None), ("tls", True, None), ("tls-nolog", True, "0"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(secure_dir: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != secure.ENV_DIR}
    if secure_dir:
        env[secure.ENV_DIR] = secure_dir
    return env


@contextlib.contextmanager
def _environ(changes: dict[str, str | None]):
    """os.environ with `changes` (None: unset) for the block: the runner's stack and
    its router inherit it."""
    saved = {k: os.environ.get(k) for k in changes}
    try:
        for k, v in changes.items():
            os.environ.pop(k, None)
            if v is not None:
                os.environ[k] = v
        yield
    finally:
        for k, v in saved.items():
            os.environ.pop(k, None)
            if v is not None:
                os.environ[k] = v


def lockstep(secure_dir: str | None, duration: float, tmp: Path) -> dict:
    """One lockstep walk; the sim's real-time factor and the wall time."""
    path = tmp / "walk.yaml"
    path.write_text(WALK.format(duration=duration))
    sc = parse_scenario(path.read_text(), str(path))
    with _environ({secure.ENV_DIR: secure_dir}):
        t0 = time.monotonic()
        with open(tmp / "stack.log", "a") as log:
            m = run_scenario(sc, lockstep=True, log=log)
        wall = time.monotonic() - t0
    return {"rtf": m["rtf"], "wall_s": round(wall, 2), "distance_m": m["distance_m"]}


def _session(endpoint: str, role: str):
    from ragno.runtime.options import NodeOptions, open_session

    opts = NodeOptions(
        mode="client",
        connect=[endpoint],
        multicast=False,
        secure_dir=os.environ.get(secure.ENV_DIR) or None,
        role=role,
    )
    opts.check()
    return open_session(opts)


def _sim_side(robot: str, endpoint: str, count: int) -> None:
    """Receive `count` commands after the warm-up; print the one-way latencies (ms)."""
    from ragno.msgs import JointCommand, keys

    got: list[float] = []

    def on(sample) -> None:
        now = time.monotonic_ns()
        msg = JointCommand.FromString(sample.payload.to_bytes())
        if msg.header.seq > WARMUP:
            got.append((now - msg.header.stamp.ToNanoseconds()) / 1e6)

    s = _session(endpoint, "sim")
    sub = s.declare_subscriber(keys.CMD_JOINTS.expr(robot), on)
    print("ready", flush=True)
    t_end = time.monotonic() + (count + WARMUP) / RATE_HZ + 30.0
    while len(got) < count and time.monotonic() < t_end:
        time.sleep(0.05)
    sub.undeclare()
    s.close()
    print(json.dumps(got))


def _gait_side(robot: str, endpoint: str, count: int) -> None:
    """Put WARMUP + `count` commands at the control rate, each with its send time."""
    from ragno.msgs import JointCommand, keys
    from ragno.runtime.endpoints import _qos_kwargs

    s = _session(endpoint, "gait")
    pub = s.declare_publisher(keys.CMD_JOINTS.expr(robot), **_qos_kwargs(keys.CMD_JOINTS.qos))
    time.sleep(READY_S)
    msg = JointCommand(position=[0.1] * 18, mode=[0] * 6)
    nxt = time.monotonic()
    for seq in range(1, WARMUP + count + 1):
        msg.header.seq = seq
        msg.header.stamp.FromNanoseconds(time.monotonic_ns())
        pub.put(msg.SerializeToString())
        nxt += 1.0 / RATE_HZ
        time.sleep(max(0.0, nxt - time.monotonic()))
    time.sleep(0.5)
    pub.undeclare()
    s.close()


def _pct(values: list[float], q: float) -> float:
    v = sorted(values)
    return round(v[min(len(v) - 1, int(q * len(v)))], 3)


def latency(secure_dir: str | None, count: int, tmp: Path) -> dict:
    """Router, sim side and gait side as processes; p50/p99 of gait -> sim (ms)."""
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    env = _env(secure_dir)
    robot = f"bench{port}"
    me = [sys.executable, __file__]
    ragno = str(Path(sys.executable).with_name("ragno"))
    with open(tmp / "router.log", "ab") as rlog:
        router = subprocess.Popen(
            [ragno, "router", "--listen", endpoint], env=env, stdout=rlog, stderr=rlog
        )
    try:
        sim = subprocess.Popen(
            [*me, "_sim", robot, endpoint, str(count)],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert sim.stdout.readline().strip() == "ready", "the sim side did not start"
        gait = subprocess.run([*me, "_gait", robot, endpoint, str(count)], env=env, timeout=300)
        out, _ = sim.communicate(timeout=60)
        lat = json.loads(out.strip().splitlines()[-1])
        if gait.returncode != 0 or not lat:
            raise RuntimeError("the gait side failed or nothing arrived")
    finally:
        router.terminate()
        router.wait(timeout=10)
    return {"p50_ms": _pct(lat, 0.5), "p99_ms": _pct(lat, 0.99), "received": len(lat)}


def _median(rounds: list[dict]) -> dict:
    """Each figure's median over the rounds."""
    return {k: round(statistics.median(r[k] for r in rounds), 3) for k in rounds[0]}


def _ratio(a: float, b: float) -> float:
    return round(a / b, 3) if b else float("nan")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ("_sim", "_gait"):
        side = _sim_side if argv[0] == "_sim" else _gait_side
        side(argv[1], argv[2], int(argv[3]))
        return 0
    p = argparse.ArgumentParser(prog="ragno bench secure", description=__doc__.split("\n")[0])
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--duration", type=float, default=6.0, help="sim seconds of the walk (6)")
    p.add_argument("--commands", type=int, default=1000, help="commands measured (1000)")
    p.add_argument("--rounds", type=int, default=2, help="alternating rounds, medians (2)")
    args = p.parse_args(argv)
    from ragno.runtime.certs import init

    runs: dict = {"lockstep": {}, "command_latency": {}}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        certs = str(tmp / "certs")
        init(certs)
        # Plain and TLS alternate, so a change in the machine's load hits both alike.
        for i in range(args.rounds):
            for mode, sdir, denial_log in MODES:
                if not args.json:
                    print(f"-- round {i + 1}, {mode}: lockstep walk, commands ...", flush=True)
                with _environ({DENIAL_LOG_ENV: denial_log}):
                    walk = lockstep(certs if sdir else None, args.duration, tmp)
                    lat = latency(certs if sdir else None, args.commands, tmp)
                runs["lockstep"].setdefault(mode, []).append(walk)
                runs["command_latency"].setdefault(mode, []).append(lat)
    out = {part: {m: _median(r) for m, r in modes.items()} for part, modes in runs.items()}
    out["rounds"] = args.rounds
    ls, cl = out["lockstep"], out["command_latency"]
    out["ratio_tls_over_plain"] = {
        "lockstep_rtf": _ratio(ls["tls"]["rtf"], ls["plain"]["rtf"]),
        "lockstep_wall": _ratio(ls["tls"]["wall_s"], ls["plain"]["wall_s"]),
        "latency_p50": _ratio(cl["tls"]["p50_ms"], cl["plain"]["p50_ms"]),
        "latency_p99": _ratio(cl["tls"]["p99_ms"], cl["plain"]["p99_ms"]),
    }
    if args.json:
        print(json.dumps(out))
        return 0
    r = out["ratio_tls_over_plain"]
    q = {m: out["lockstep"][m] | out["command_latency"][m] for m in out["lockstep"]}
    print(f"{'':22}{'plain':>9}{'tls+acl':>9}{'ratio':>7}{'(no log)':>10}")
    rows = [
        ("lockstep rtf (x)", "rtf", r["lockstep_rtf"]),
        ("lockstep wall (s)", "wall_s", r["lockstep_wall"]),
        ("gait->sim p50 (ms)", "p50_ms", r["latency_p50"]),
        ("gait->sim p99 (ms)", "p99_ms", r["latency_p99"]),
    ]
    for name, k, ratio in rows:
        print(f"{name:22}{q['plain'][k]:>9}{q['tls'][k]:>9}{ratio:>7}{q['tls-nolog'][k]:>10}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
