"""ragno.runtime.wire and the sim's state bytes: byte for byte what protobuf itself writes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scripted import tripod_command

from ragno.msgs import BodyPose, Clock, FootContacts, Header, Imu, JointState
from ragno.runtime import codec, wire
from ragno.scenario import parse_scenario
from ragno.twin.engine import SimEngine


@pytest.mark.parametrize("n", [0, 1, 127, 128, 300, 2**31 - 1, 2**32, 2**63, 2**64 - 1])
def test_varint_is_protobufs(n):
    assert wire.uint(wire.Fields(Header).seq, n) == Header(seq=n).SerializeToString()


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 20_000_000, 3_600_123_456_789])
@pytest.mark.parametrize("seq", [0, 1, 200, 2**40])
def test_header_is_protobufs(ns, seq):
    ref = Header(seq=seq)
    ref.stamp.FromNanoseconds(ns)
    ref.stamp.seconds = ns // 1_000_000_000  # present even at 0 s, 0 ns
    assert wire.header(ns, seq) == ref.SerializeToString()
    framed = Header(seq=seq, frame_id="body")
    framed.stamp.CopyFrom(ref.stamp)
    assert wire.header(ns, seq, "body") == framed.SerializeToString()


@pytest.mark.parametrize("v", [0.0, -0.0, 1.0, -2.5e-300, 1e300, math.inf, -math.inf])
def test_double_defaults_follow_proto3(v):
    f = wire.Fields(Imu)
    assert wire.double(f.accel_x, v) == Imu(accel_x=v).SerializeToString()


def test_packed_and_empty_repeated_fields():
    f = wire.Fields(JointState)
    rng = np.random.default_rng(1)
    q = rng.normal(size=18)
    b = rng.random(6) > 0.5
    ref = JointState(position=q.tolist(), blocked=b.tolist())
    assert (
        wire.packed_doubles(f.position, q) + wire.packed_bools(f.blocked, b)
        == ref.SerializeToString()
    )
    assert wire.packed_doubles(f.velocity, np.zeros(0)) == b""
    assert wire.string(wire.Fields(BodyPose).source, "") == b""


def _reference(e: SimEngine, head: Header, rejected: int, lockstep: bool, rtf: float, inputs=0):
    """The five messages built field by field with protobuf, from the engine's state."""
    js = JointState(
        position=e._meas.tolist(),
        velocity=e._meas_velocity.tolist(),
        effort=e._net.tolist(),
        blocked=e.blocked.tolist(),
        watchdog_tripped=e.watchdog_tripped,
        command_seq=e.command_seq,
        supply_current_a=e._current,
        commands_rejected=e.commands_rejected + rejected,
    )
    fc = FootContacts(contact=e.switches.closed.tolist(), force=np.asarray(e._touch).tolist())
    ax, ay, gz, roll, pitch = e._imu_reading
    imu = Imu(accel_x=ax, accel_y=ay, gyro_z=gz, roll=roll, pitch=pitch)
    t = e.truth_msg()  # its values; the bytes are compared below field by field
    pose = BodyPose(
        x=t.x,
        y=t.y,
        z=t.z,
        roll=t.roll,
        pitch=t.pitch,
        yaw=t.yaw,
        vx=t.vx,
        vy=t.vy,
        wz=t.wz,
        source="ground_truth",
    )
    clock = Clock(sim_time=e.time, tick=e.tick, lockstep=lockstep, rtf=rtf, inputs=inputs)
    out = []
    for m in (js, fc, imu, pose, clock):
        m.header.CopyFrom(head)
        out.append(m.SerializeToString())
    return out


@pytest.mark.parametrize("ticks", [0, 1, 37])
def test_sim_state_payloads_parse_as_protobufs_own(ticks):
    e = SimEngine(parse_scenario("name: w\nduration: 60\nterrain: {kind: slope, angle_deg: 5}\n"))
    for k in range(ticks):
        assert e.apply(tripod_command(k * e.period, vx=0.08)) is None
        e.step()
    ns = int(e.time * 1e9)
    head = Header(seq=ticks + 1)
    head.stamp.FromNanoseconds(ns)
    head.stamp.seconds = ns // 1_000_000_000
    lockstep = ticks % 2 == 0
    inputs = 3 * ticks  # commands for the gait put so far (0: the field left out)
    got = e.state_payloads(wire.header(ns, ticks + 1), 2, lockstep, 31.5, inputs)
    want = _reference(e, head, 2, lockstep, 31.5, inputs)
    for cls, payload, ref in zip(
        (JointState, FootContacts, Imu, BodyPose, Clock), got, want, strict=True
    ):
        # Every scalar is written, zeros too (protobuf leaves them out): same message.
        msg = cls.FromString(payload)
        assert msg == cls.FromString(ref), cls.__name__
        assert msg.SerializeToString() == ref
        codec.validate(msg)  # what every receiver checks
    # The message forms are those bytes parsed (no header).
    sent = JointState.FromString(got[0])
    sent.ClearField("header")
    assert e.joint_state_msg(2) == sent
    assert e.clock_msg(True).tick == e.tick and not e.clock_msg(True).HasField("header")


def test_nonfinite_rtf_is_sent_as_zero():
    e = SimEngine(parse_scenario("name: w\nduration: 60\n"))
    assert Clock.FromString(e.state_payloads(None, 0, False, math.nan)[4]).rtf == 0.0
