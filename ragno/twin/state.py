"""A sim tick as one float64 vector (the physics side fills it) and its messages as wire bytes.

Why a vector: Python code right after a tick of MuJoCo runs several times slower than in a
hot loop (MuJoCo has taken the caches), so the physics process does as little of it as
possible: a few numpy copies into this vector and one send. The service process, whose
core is otherwise idle, turns it into the protobuf wire bytes (`payloads`, or one
message's builder): tags from the generated descriptors (ragno.runtime.wire), arrays by
`tobytes`, the scalars of a message by one struct call. Every scalar is written, zeros
too — valid proto3, parsed exactly like protobuf's own bytes (which leave zeros out);
tests check both against protobuf.
"""

from __future__ import annotations

import math
import struct

import numpy as np

from ragno.msgs import BodyPose, Clock, FootContacts, Imu, JointState
from ragno.runtime import wire

N_LEGS, N_JOINTS = 6, 18

# Layout of the vector.
POS, VEL, EFF = slice(0, 18), slice(18, 36), slice(36, 54)
BLOCKED, CONTACT, FORCE = slice(54, 60), slice(60, 66), slice(66, 72)
IMU = slice(72, 77)  # accel_x, accel_y, gyro_z, roll, pitch
QPOS, QVEL = slice(77, 84), slice(84, 90)  # free joint: position + quaternion, velocity
WATCHDOG, COMMAND_SEQ, CURRENT, REJECTED = 90, 91, 92, 93  # REJECTED: by the engine
TIME, TICK, LOCKSTEP, RTF = 94, 95, 96, 97
INPUTS = 98  # lockstep: the gait's commands put so far (Clock.inputs)
SIZE = 99


def fill(
    e, out: np.ndarray, lockstep: bool = False, rtf: float = 0.0, inputs: int = 0
) -> np.ndarray:
    """The engine's present tick into `out` (SIZE float64); `inputs` is Clock.inputs."""
    out[POS] = e._meas
    out[VEL] = e._meas_velocity
    out[EFF] = e._net
    out[BLOCKED] = e.blocked
    out[CONTACT] = e.switches.closed
    out[FORCE] = e._touch
    out[IMU] = e._imu_reading
    d = e.d
    out[QPOS] = d.qpos[:7]
    out[QVEL] = d.qvel[:6]
    out[WATCHDOG:] = (
        e.watchdog_tripped,
        e.command_seq,
        e._current,
        e.commands_rejected,
        d.time,
        e.tick,
        lockstep,
        rtf if math.isfinite(rtf) else 0.0,
        inputs,
    )
    return out


_JS, _FC, _IMU, _POSE, _CLOCK = (
    wire.Fields(c) for c in (JointState, FootContacts, Imu, BodyPose, Clock)
)
_HEADER_TAG = _JS.header  # field 1 in every message
# Fixed-length packed arrays: tag and length once.
_P_POS, _P_VEL, _P_EFF = (
    t + wire.varint(8 * N_JOINTS) for t in (_JS.position, _JS.velocity, _JS.effort)
)
_P_BLOCKED = _JS.blocked + wire.varint(N_LEGS)
_P_CONTACT, _P_FORCE = _FC.contact + wire.varint(N_LEGS), _FC.force + wire.varint(8 * N_LEGS)
_TRUTH_SOURCE = wire.string(_POSE.source, "ground_truth")


def _tags(fields: wire.Fields, names: tuple) -> tuple:
    tags = tuple(getattr(fields, n) for n in names)
    assert all(len(t) == 1 for t in tags), "struct packing needs one-byte tags"
    return tuple(t[0] for t in tags)


_JS_TAGS = _tags(_JS, ("watchdog_tripped", "supply_current_a"))
_JS_SCALARS = struct.Struct("<B?Bd")
_IMU_TAGS = _tags(_IMU, ("accel_x", "accel_y", "gyro_z", "roll", "pitch"))
_IMU_SCALARS = struct.Struct("<" + "Bd" * 5)
_POSE_TAGS = _tags(_POSE, ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "wz"))
_POSE_SCALARS = struct.Struct("<" + "Bd" * 9)
_CLOCK_TAGS = _tags(_CLOCK, ("sim_time", "lockstep", "rtf"))
_CLOCK_SCALARS = struct.Struct("<BdB?Bd")


def _interleave(tags: tuple, values) -> list:
    out = [0] * (2 * len(tags))
    out[::2] = tags
    out[1::2] = values
    return out


def header_field(head: bytes | None) -> bytes:
    """The header field of every message of a tick: `head` the Header's bytes
    (wire.header), None for no header."""
    return b"" if head is None else wire.message(_HEADER_TAG, head)


def joints(v: np.ndarray, h: bytes, rejected_elsewhere: int = 0) -> bytes:
    """state/joints of the vector `v`; `h` its header field (header_field);
    `rejected_elsewhere` adds commands the codec dropped to the engine's count."""
    watchdog, command_seq, current, rejected = v[WATCHDOG : REJECTED + 1].tolist()
    return b"".join(
        (
            h,
            _P_POS,
            v[POS].tobytes(),
            _P_VEL,
            v[VEL].tobytes(),
            _P_EFF,
            v[EFF].tobytes(),
            _P_BLOCKED,
            (v[BLOCKED] != 0).tobytes(),
            _JS_SCALARS.pack(_JS_TAGS[0], watchdog != 0, _JS_TAGS[1], current),
            wire.uint(_JS.command_seq, int(command_seq)),
            wire.uint(_JS.commands_rejected, int(rejected) + rejected_elsewhere),
        )
    )


def contacts(v: np.ndarray, h: bytes) -> bytes:
    """state/contacts of the vector `v`."""
    return b"".join((h, _P_CONTACT, (v[CONTACT] != 0).tobytes(), _P_FORCE, v[FORCE].tobytes()))


def imu(v: np.ndarray, h: bytes) -> bytes:
    """state/imu of the vector `v`."""
    return h + _IMU_SCALARS.pack(*_interleave(_IMU_TAGS, v[IMU].tolist()))


def pose(v: np.ndarray, h: bytes) -> bytes:
    """truth/pose of the vector `v`."""
    px, py, pz, w, x, y, z = v[QPOS].tolist()
    vx, vy, _, p, q, r = v[QVEL].tolist()
    # ZYX angles of the body quaternion (as kinematics.matrix_rpy). Free joint: linear
    # velocity in the world frame, angular in the body frame; the world yaw rate is the
    # third row of R times it.
    values = (
        px,
        py,
        pz,
        math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
        math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))),
        math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
        vx,
        vy,
        2 * (x * z - w * y) * p + 2 * (y * z + w * x) * q + (1 - 2 * (x * x + y * y)) * r,
    )
    return h + _POSE_SCALARS.pack(*_interleave(_POSE_TAGS, values)) + _TRUTH_SOURCE


def clock(v: np.ndarray, h: bytes) -> bytes:
    """sim/clock of the vector `v`."""
    sim_time, tick, lockstep, rtf, inputs = v[TIME : INPUTS + 1].tolist()
    return (
        h
        + _CLOCK_SCALARS.pack(
            _CLOCK_TAGS[0], sim_time, _CLOCK_TAGS[1], lockstep != 0, _CLOCK_TAGS[2], rtf
        )
        + wire.uint(_CLOCK.tick, int(tick))
        + wire.uint(_CLOCK.inputs, int(inputs))
    )


def payloads(v: np.ndarray, head: bytes | None = None, rejected_elsewhere: int = 0) -> tuple:
    """(state/joints, state/contacts, state/imu, truth/pose, sim/clock) wire bytes of the
    vector `v`, in publishing order, one header for all (header_field)."""
    h = header_field(head)
    return joints(v, h, rejected_elsewhere), contacts(v, h), imu(v, h), pose(v, h), clock(v, h)


def header_for(v: np.ndarray, seq: int) -> bytes:
    """The Header bytes of the vector's tick: its sim time, the given seq."""
    return wire.header(int(v[TIME] * 1e9), seq)
