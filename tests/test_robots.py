"""Two robots on one router at once, each its own stack (sim, gait) and RAGNO_ROBOT name,
walking different scenarios in lockstep: their keys never cross, each moves as its scenario
says, and a robot beside another gives the same figures as alone."""

from __future__ import annotations

import threading
import uuid
from collections import defaultdict
from pathlib import Path

import pytest
from local_stack import free_port, router_client, stack_env

from ragno.experiment.runner import run_scenario
from ragno.launch.launcher import Stack
from ragno.msgs import keys
from ragno.runtime import codec
from ragno.scenario import parse_scenario

REPO = Path(__file__).resolve().parent.parent
FORWARD = """\
name: robot-forward
terrain: {kind: flat}
gait: {type: tripod, step_height: 0.02}
timeline:
  - {t: 0.2, velocity: {vx: 0.12}}
duration: 2.0
"""
SIDEWAYS = """\
name: robot-sideways
terrain: {kind: flat, friction: 0.7}
gait: {type: ripple}
timeline:
  - {t: 0.2, velocity: {vy: -0.06}}
duration: 2.6
"""
# What each robot's commanders and its sim publish: the keys the test reads back.
SEEN = (keys.CMD_VELOCITY, keys.GAIT_PHASE, keys.SIM_CLOCK, keys.TRUTH_POSE)


def _scenario(tmp: Path, text: str):
    path = tmp / (text.split("\n")[0].split()[-1] + ".yaml")
    path.write_text(text)
    return parse_scenario(text, str(path))


class Everything:
    """Every sample on the router (ragno/**), decoded where the key is one of SEEN."""

    def __init__(self):
        self.lock = threading.Lock()
        self.keys: set[str] = set()
        self.msgs: dict[tuple[str, str], list] = defaultdict(list)  # (robot, key) -> msgs

    def on_sample(self, sample) -> None:
        key = str(sample.key_expr)
        with self.lock:
            self.keys.add(key)
        parts = key.split("/", 2)
        for spec in SEEN:
            if len(parts) == 3 and parts[2] == spec.template:
                m = codec.decode(spec, sample.payload.to_bytes())
                with self.lock:
                    self.msgs[(parts[1], spec.template)].append(m)


@pytest.mark.slow
@pytest.mark.timeout(900)  # three lockstep walks; minutes on a loaded 2-core machine
def test_two_robots_on_one_router_never_cross(tmp_path):
    a_sc, b_sc = _scenario(tmp_path, FORWARD), _scenario(tmp_path, SIDEWAYS)
    a, b = f"ra{uuid.uuid4().hex[:6]}", f"rb{uuid.uuid4().hex[:6]}"
    port = free_port()
    log = open(tmp_path / "services.log", "w")
    seen = Everything()
    results: dict[str, dict] = {}
    errors: list[BaseException] = []

    def walk(robot, sc):
        try:
            results[robot] = run_scenario(
                sc,
                lockstep=True,
                robot=robot,
                router_port=port,
                log=log,
                extra_services={"reflex": None},
            )
        except BaseException as exc:  # reported by the test thread
            errors.append(exc)

    router = Stack(
        str(REPO / "compose.yaml"), services=["router"], env=stack_env("r0", port), out=log
    )
    with router:
        session = router_client(port)
        sub = session.declare_subscriber("ragno/**", seen.on_sample)
        try:
            threads = [
                threading.Thread(target=walk, args=(r, s)) for r, s in ((a, a_sc), (b, b_sc))
            ]
            for t in threads:
                t.start()
            for t in threads:
                t.join(timeout=400)
        finally:
            sub.undeclare()
            session.close()
    assert not errors, errors
    log.close()
    # only the two robots' keys on the router, and each robot's gait and sim on its own
    assert seen.keys and all(k.split("/")[1] in (a, b) for k in seen.keys), sorted(seen.keys)
    for robot in (a, b):  # the whole stack of each: sim, gait and reflex
        for svc in ("sim", "gait", "reflex"):
            assert f"ragno/{robot}/health/{svc}" in seen.keys, (robot, svc)
    # each robot's commands are its own scenario's, and so is its gait
    va = {(round(m.vx, 5), round(m.vy, 5)) for m in seen.msgs[(a, "cmd/velocity")]}
    vb = {(round(m.vx, 5), round(m.vy, 5)) for m in seen.msgs[(b, "cmd/velocity")]}
    assert va == {(0.12, 0.0)} and vb == {(0.0, -0.06)}
    assert {m.gait for m in seen.msgs[(a, "gait/phase")]} == {1}  # tripod
    assert {m.gait for m in seen.msgs[(b, "gait/phase")]} == {3}  # ripple
    # each sim ran its own scenario's length, tick for tick
    for robot, sc in ((a, a_sc), (b, b_sc)):
        ticks = {m.tick for m in seen.msgs[(robot, "sim/clock")]}
        assert ticks == set(range(1, max(ticks) + 1)), robot  # every tick, none foreign
        assert abs(max(ticks) - sc.duration / 0.02) <= 3, (robot, max(ticks))
    # and each moved as its scenario says: forward, and to the right
    ma, mb = results[a], results[b]
    assert ma["final_pose"]["x"] > 0.12 and abs(ma["final_pose"]["y"]) < 0.03, ma
    assert mb["final_pose"]["y"] < -0.05 and abs(mb["final_pose"]["x"]) < 0.03, mb
    assert ma["final_gait"] == "tripod" and mb["final_gait"] == "ripple"
    # beside another robot, a lockstep walk is the same as alone on its own router
    alone = run_scenario(
        a_sc, lockstep=True, log=open(tmp_path / "alone.log", "w"), extra_services={"reflex": None}
    )
    same = {k: v for k, v in alone.items() if k != "rtf"}
    assert same == {k: v for k, v in ma.items() if k != "rtf"}
