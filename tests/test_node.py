"""The node runtime over real Zenoh sessions in separate processes (a real service: reflex)."""

from __future__ import annotations

import json
import time

from conftest import wait_until

from ragno.cli.params import alive, query
from ragno.msgs import FootContacts, GaitPhase, Health, JointState, LegPhase, ReflexEvent, keys
from ragno.runtime import codec


def _health_listener(zsession, robot):
    seen = []
    sub = zsession.declare_subscriber(
        keys.HEALTH.expr(robot, "reflex"),
        lambda s: seen.append(codec.decode(keys.HEALTH, s.payload.to_bytes())),
    )
    return seen, sub


def test_service_lifecycle_over_zenoh(start_service, zsession, robot_name):
    health, sub = _health_listener(zsession, robot_name)
    svc = start_service("reflex")
    assert wait_until(lambda: "reflex" in alive(zsession, robot_name, 0.5), 10), svc.output()

    # Parameter query: get, set, and a rejected set that changes nothing.
    body = query(zsession, robot_name, "reflex", None, 2.0)
    assert body["params"]["early_margin_s"] == 0.06
    body = query(zsession, robot_name, "reflex", {"missed_grace_s": 0.2}, 2.0)
    assert body["params"]["missed_grace_s"] == 0.2
    try:
        query(zsession, robot_name, "reflex", {"missed_grace_s": -1}, 2.0)
        raise AssertionError("negative grace accepted")
    except ValueError as exc:
        assert "below the minimum" in str(exc)
    assert query(zsession, robot_name, "reflex", None, 2.0)["params"]["missed_grace_s"] == 0.2

    # Malformed messages are rejected and counted; the service lives on and still works.
    zsession.put(keys.STATE_CONTACTS.expr(robot_name), b"\xff\xfe not protobuf")
    bad = FootContacts(contact=[True] * 3)  # wrong length
    bad.header.seq = 1
    zsession.put(keys.STATE_CONTACTS.expr(robot_name), bad.SerializeToString())
    events = []
    esub = zsession.declare_subscriber(
        keys.REFLEX_EVENTS.expr(robot_name),
        lambda s: events.append(codec.decode(keys.REFLEX_EVENTS, s.payload.to_bytes())),
    )
    state = JointState(position=[0.0] * 18, blocked=[False, True, False, False, False, False])
    state.header.stamp.FromNanoseconds(1)
    zsession.put(keys.STATE_JOINTS.expr(robot_name), state.SerializeToString())
    assert wait_until(lambda: events, 5), svc.output()
    assert events[0].leg == 1 and events[0].kind == ReflexEvent.KIND_BLOCKED
    assert wait_until(lambda: any(h.rejected for h in health), 5)
    rejected = [h for h in health if h.rejected][-1].rejected
    assert rejected[keys.STATE_CONTACTS.expr(robot_name)] == 2
    assert "Wire format" in svc.output() or "cannot parse" in svc.output()

    rc, took = svc.terminate()
    assert rc == 0, svc.output()
    assert took < 2.0
    assert wait_until(lambda: "reflex" not in alive(zsession, robot_name, 0.3), 3)
    assert any(h.state == Health.STATE_STOPPING for h in health)
    esub.undeclare()
    sub.undeclare()


def test_missed_contact_event_end_to_end(start_service, zsession, robot_name):
    svc = start_service("reflex", "--missed-grace-s", "0.05")
    assert wait_until(lambda: "reflex" in alive(zsession, robot_name, 0.5), 10), svc.output()
    events = []
    sub = zsession.declare_subscriber(
        keys.REFLEX_EVENTS.expr(robot_name),
        lambda s: events.append(codec.decode(keys.REFLEX_EVENTS, s.payload.to_bytes())),
    )

    def phase(swing_leg0: bool, t: float) -> bytes:
        m = GaitPhase(legs=[LegPhase(swing=(i == 0 and swing_leg0)) for i in range(6)])
        m.header.stamp.FromNanoseconds(int(t * 1e9))
        return m.SerializeToString()

    def contacts(c0: bool, t: float) -> bytes:
        m = FootContacts(contact=[c0] + [True] * 5)
        m.header.stamp.FromNanoseconds(int(t * 1e9))
        return m.SerializeToString()

    k_phase, k_cont = keys.GAIT_PHASE.expr(robot_name), keys.STATE_CONTACTS.expr(robot_name)
    zsession.put(k_phase, phase(True, 1.0))
    zsession.put(k_cont, contacts(False, 1.0))
    time.sleep(0.1)
    zsession.put(k_phase, phase(False, 1.2))  # touchdown scheduled, but no ground
    # Keys arrive on separate threads: keep the contacts streaming as the robot does.
    for i in range(50):
        zsession.put(k_cont, contacts(False, 1.22 + 0.02 * i))
        if wait_until(lambda: events, 0.02):
            break
    assert wait_until(lambda: events, 5), svc.output()
    assert events[0].kind == ReflexEvent.KIND_MISSED_CONTACT and events[0].leg == 0
    sub.undeclare()
    assert svc.terminate()[0] == 0


def test_params_cli_ping(start_service, service_env, robot_name, zsession):
    import subprocess

    from conftest import RAGNO

    r = subprocess.run(
        [RAGNO, "params", "reflex", "--ping", "--timeout", "0.5"],
        env=service_env,
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert r.returncode == 1  # nothing running yet
    start_service("reflex")
    assert wait_until(lambda: "reflex" in alive(zsession, robot_name, 0.5), 10)
    r = subprocess.run(
        [RAGNO, "params", "reflex"], env=service_env, capture_output=True, text=True, timeout=20
    )
    assert r.returncode == 0 and json.loads(r.stdout)["early_margin_s"] == 0.06


def test_a_command_ring_holds_its_newest_and_counts_a_full_drain(robot_name):
    """Node.ring over real sessions: a burst beyond the capacity keeps the newest messages,
    the drain that finds the ring full is counted (the gait's `command_rings_full`), and a
    malformed command is rejected and counted on its key, never returned."""
    import zenoh
    from local_stack import free_port

    from ragno.msgs import VelocityCommand
    from ragno.runtime.node import Node
    from ragno.runtime.options import NodeOptions

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    opts = NodeOptions(robot=robot_name, listen=[endpoint], multicast=False)
    key = keys.CMD_VELOCITY.expr(robot_name)
    with Node("ringtest", opts, install_signals=False) as node:
        ring = node.ring(keys.CMD_VELOCITY, capacity=8)
        conf = zenoh.Config()
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        with zenoh.open(conf) as sender:
            time.sleep(0.5)  # the link up before the burst
            for i in range(20):
                cmd = VelocityCommand()
                cmd.header.seq = i + 1
                cmd.vx = 0.001 * i
                sender.put(key, cmd.SerializeToString())
            time.sleep(1.0)  # delivered over loopback
            assert [m.header.seq for m in ring.drain()] == list(range(13, 21))
            assert ring.full == 1
            sender.put(key, b"\xff\xfe not protobuf")
            assert wait_until(lambda: ring.drain() == [] and node.rejected.get(key) == 1, 5)
            assert ring.full == 1 and ring.taken == 9
