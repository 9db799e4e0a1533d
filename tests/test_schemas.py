"""Schemas: generated code matches the .proto files; decoding validates and names the problem."""

from __future__ import annotations

import math

import codegen
import pytest

from ragno.msgs import (
    MESSAGE_TYPES,
    CompressedImage,
    FootContacts,
    GaitPhase,
    JointCommand,
    ReflexEvent,
    VelocityCommand,
    keys,
)
from ragno.robot import kinematics
from ragno.runtime import codec


def test_generated_code_matches_schemas():
    assert codegen.check() == [], "run `make proto`"


def test_render_keys_rejects_unknown_fields(tmp_path):
    bad = tmp_path / "keys.yaml"
    bad.write_text(
        "robot_default: r\nqos: {a: {reliability: reliable}}\n"
        "keys:\n  X: {key: x, type: ragno.Imu, qos: a, colour: red}\n"
    )
    with pytest.raises(SystemExit, match="unknown fields.*colour"):
        codegen.render_keys(bad)


def test_every_key_names_a_known_type():
    for spec in keys.ALL:
        assert spec.type_name in MESSAGE_TYPES or spec.type_name in ("liveliness", "queryable")
        assert spec.expr("r1", "svc").startswith("ragno/r1/")


def test_key_expr_rejects_bad_robot():
    with pytest.raises(ValueError, match="bad robot"):
        keys.CMD_JOINTS.expr("a/b")
    with pytest.raises(ValueError, match="needs a service"):
        keys.HEALTH.expr("r1")


def _cmd(**kw) -> JointCommand:
    m = JointCommand(position=list(kinematics.standing_joints().reshape(-1)), **kw)
    m.header.seq = 1
    return m


def test_valid_joint_command_round_trips():
    m = _cmd()
    out = codec.decode(keys.CMD_JOINTS, codec.encode(m))
    assert list(out.position) == list(m.position)


@pytest.mark.parametrize(
    "mutate, reason",
    [
        (lambda m: m.position.__setitem__(4, math.nan), r"position\[4\] is nan"),
        (lambda m: m.position.__setitem__(0, math.inf), r"position\[0\] is inf"),
        (lambda m: m.position.pop(), "has 17 values, expected 18"),
        (lambda m: m.position.__setitem__(7, 9.0), r"position\[7\] \(leg 2 joint 1\).*outside"),
        (lambda m: m.mode.extend([1, 1]), "mode has 2 values, expected 6"),
        (lambda m: m.ClearField("header"), "missing field header"),
    ],
)
def test_bad_joint_commands_are_rejected_with_a_reason(mutate, reason):
    m = _cmd()
    mutate(m)
    with pytest.raises(codec.MessageError, match=reason) as err:
        codec.decode(keys.CMD_JOINTS, m.SerializeToString(), key="ragno/r/cmd/joints")
    assert "ragno.JointCommand" in str(err.value) and "ragno/r/cmd/joints" in str(err.value)
    with pytest.raises(codec.MessageError):
        codec.encode(m)  # and nothing malformed is ever sent


def test_garbage_bytes_and_wrong_type_are_rejected():
    with pytest.raises(codec.MessageError, match="cannot parse"):
        codec.decode(keys.CMD_JOINTS, b"\xff\xff\xff\xff")
    # A VelocityCommand's bytes read as JointCommand: parses, but breaks the contract.
    v = VelocityCommand(vx=0.1)
    v.header.seq = 3
    with pytest.raises(codec.MessageError):
        codec.decode(keys.CMD_JOINTS, v.SerializeToString())


def test_other_validators():
    v = VelocityCommand(vx=5.0)
    v.header.seq = 1
    with pytest.raises(codec.MessageError, match="exceeds"):
        codec.validate(v)
    c = FootContacts(contact=[True] * 6, force=[1.0] * 5)
    c.header.seq = 1
    with pytest.raises(codec.MessageError, match="force has 5"):
        codec.validate(c)
    e = ReflexEvent(leg=6)
    e.header.seq = 1
    with pytest.raises(codec.MessageError, match="leg 6 does not exist"):
        codec.validate(e)
    with pytest.raises(codec.MessageError, match="format 'bmp'"):
        codec.validate(CompressedImage(format="bmp", data=b"x"))


def test_hold_command_needs_no_positions():
    m = JointCommand(hold=True)
    m.header.seq = 1
    codec.validate(m)


@pytest.mark.parametrize("field", ["phase", "touchdown_in"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_float_of_any_leg_is_named(field, bad):
    m = GaitPhase(stability_margin=0.05)
    m.header.seq = 1
    for leg in range(6):
        m.legs.add(swing=leg % 2 == 0, phase=0.1 * leg, touchdown_in=0.2)
    codec.validate(m)
    setattr(m.legs[4], field, bad)
    with pytest.raises(codec.MessageError, match=rf"field legs\[4\]\.{field} is {bad}"):
        codec.validate(m)
