"""Encoding and validated decoding of the stack's messages: malformed input is a typed error."""

from __future__ import annotations

import math
import operator
from itertools import chain

from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import DecodeError, Message

from ragno.msgs import MESSAGE_TYPES
from ragno.msgs.keyspec import KeySpec

N_LEGS = 6
N_JOINTS = 18
MAX_LINEAR_SPEED = 2.0  # m/s: anything faster is not a command for this robot
MAX_YAW_RATE = 10.0  # rad/s
_FLOATS = (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT)


class MessageError(ValueError):
    """A message that failed to decode or validate; names the key, type and reason."""

    def __init__(self, reason: str, key: str = "", type_name: str = ""):
        self.reason, self.key, self.type_name = reason, key, type_name
        where = " ".join(x for x in (type_name, f"on {key}" if key else "") if x)
        super().__init__(f"rejected {where}: {reason}" if where else reason)


def message_class(type_name: str) -> type[Message]:
    try:
        return MESSAGE_TYPES[type_name]
    except KeyError:
        raise KeyError(f"unknown message type {type_name!r}") from None


def _check_finite(msg: Message, path: str = "") -> None:
    for name, kind, extra in _plan(msg.DESCRIPTOR):
        if kind == _SCALARS:  # `name`: the single float fields' names, `extra` their getter
            values = extra(msg)
            if not all(map(math.isfinite, values)):
                i = next(i for i, v in enumerate(values) if not math.isfinite(v))
                raise MessageError(f"field {path}{name[i]} is {values[i]}")
            continue
        value = getattr(msg, name)
        if kind == _FLOAT:  # a repeated one
            # one C copy to a list, then a C loop over it (iterating protobuf's container
            # itself costs twice as much); the bad one found only if bad
            values = value[:]
            if not all(map(math.isfinite, values)):
                i = next(i for i, v in enumerate(values) if not math.isfinite(v))
                raise MessageError(f"field {path}{name}[{i}] is {values[i]}")
        elif kind == _FLOAT_MAP:
            for k, v in value.items():
                if not math.isfinite(v):
                    raise MessageError(f"field {path}{name}[{k!r}] is {v}")
        elif kind == _SCALAR_ITEMS:  # `extra`: the item type's getter of its float fields
            if not all(map(math.isfinite, chain.from_iterable(map(extra, value)))):
                for i, item in enumerate(value):  # the path built only for the bad one
                    _check_finite(item, f"{path}{name}[{i}].")
        elif extra:  # a repeated message
            for i, item in enumerate(value):
                try:
                    _check_finite(item)
                except MessageError:  # the path built only for the one that is bad
                    _check_finite(item, f"{path}{name}[{i}].")
        elif msg.HasField(name):
            _check_finite(value, f"{path}{name}.")


_FLOAT, _FLOAT_MAP, _MESSAGE, _SCALARS, _SCALAR_ITEMS = 0, 1, 2, 3, 4
_PLANS: dict = {}


def _scalars(names: tuple):
    """The plan's entry for a type's single float fields: read in one C call
    (operator.attrgetter), checked in one C loop (a Python loop over them costs several
    times more: a BodyPose has nine)."""
    if len(names) == 1:
        return (names, _SCALARS, lambda m, n=names[0]: (getattr(m, n),))
    return (names, _SCALARS, operator.attrgetter(*names))


def _plan(desc) -> tuple:
    """The fields of a message type that can hold a float, at any depth (cached per
    type: the generic walk over ListFields is too slow to repeat for every message), its
    single float fields in one entry (`_scalars`). A type that contains itself is not
    walked into (the schemas have none)."""
    plan = _PLANS.get(desc)
    if plan is None:
        _PLANS[desc] = ()  # a recursive type ends here while it is planned
        out, scalars = [], []
        for fd in desc.fields:
            if fd.type in _FLOATS and not _is_repeated(fd):
                scalars.append(fd.name)
            elif fd.type in _FLOATS:
                out.append((fd.name, _FLOAT, True))
            elif fd.type == FieldDescriptor.TYPE_MESSAGE:
                if fd.message_type.GetOptions().map_entry:
                    if fd.message_type.fields_by_name["value"].type in _FLOATS:
                        out.append((fd.name, _FLOAT_MAP, True))
                elif item := _plan(fd.message_type):
                    if _is_repeated(fd) and len(item) == 1 and item[0][1] == _SCALARS:
                        # a repeated message of single floats only (GaitPhase's legs):
                        # every item's floats through its getter, in one C loop
                        out.append((fd.name, _SCALAR_ITEMS, item[0][2]))
                    else:
                        out.append((fd.name, _MESSAGE, _is_repeated(fd)))
        if scalars:
            out.insert(0, _scalars(tuple(scalars)))
        plan = _PLANS[desc] = tuple(out)
    return plan


def _is_repeated(fd: FieldDescriptor) -> bool:
    # protobuf >= 5 has is_repeated; older has label.
    rep = getattr(fd, "is_repeated", None)
    return bool(rep) if rep is not None else fd.label == FieldDescriptor.LABEL_REPEATED


_LIMITS: list[tuple[float, float]] | None = None


def _joint_limits() -> list[tuple[float, float]]:
    """18 (low, high) joint limits in radians, from the one kinematics source (cached:
    this runs for every joint command on every hop)."""
    global _LIMITS
    if _LIMITS is None:
        from ragno.robot import kinematics

        _LIMITS = [(float(lo), float(hi)) for lo, hi in kinematics.JOINT_LIMITS_18]
    return _LIMITS


def _need_len(name: str, values, n: int, allow_empty: bool = False) -> None:
    if allow_empty and len(values) == 0:
        return
    if len(values) != n:
        raise MessageError(f"field {name} has {len(values)} values, expected {n}")


def _validate_joint_command(m) -> None:
    position = m.position[:]  # one C copy to a list, iterated three times
    if not (m.hold or m.relax) or len(position):
        _need_len("position", position, N_JOINTS)
        low, high = _joint_bounds()
        # Two C loops over the 18 values; the per-joint walk only to name the bad one.
        # They are the type's finite check too (`validate` runs no other): NaN compares
        # false and an infinity is outside every range.
        if not (all(map(operator.le, low, position)) and all(map(operator.le, position, high))):
            for i, (q, (lo, hi)) in enumerate(zip(position, _joint_limits(), strict=False)):
                if not math.isfinite(q):
                    raise MessageError(f"field position[{i}] is {q}")
                if not lo - 1e-9 <= q <= hi + 1e-9:
                    raise MessageError(
                        f"position[{i}] (leg {i // 3} joint {i % 3}) = {q:.4f} rad is outside "
                        f"the servo range [{lo:.4f}, {hi:.4f}]"
                    )
    _need_len("mode", m.mode, N_LEGS, allow_empty=True)


_BOUNDS: tuple[list[float], list[float]] | None = None


def _joint_bounds() -> tuple[list[float], list[float]]:
    """The joint limits widened by the 1e-9 rad tolerance, as two lists."""
    global _BOUNDS
    if _BOUNDS is None:
        lim = _joint_limits()
        _BOUNDS = ([lo - 1e-9 for lo, _ in lim], [hi + 1e-9 for _, hi in lim])
    return _BOUNDS


def _validate_joint_state(m) -> None:
    _need_len("position", m.position, N_JOINTS)
    _need_len("velocity", m.velocity, N_JOINTS, allow_empty=True)
    _need_len("effort", m.effort, N_JOINTS, allow_empty=True)
    _need_len("blocked", m.blocked, N_LEGS, allow_empty=True)


def _validate_contacts(m) -> None:
    _need_len("contact", m.contact, N_LEGS)
    _need_len("force", m.force, N_LEGS, allow_empty=True)


def _validate_velocity(m) -> None:
    if math.hypot(m.vx, m.vy) > MAX_LINEAR_SPEED:
        raise MessageError(f"speed {math.hypot(m.vx, m.vy):.2f} m/s exceeds {MAX_LINEAR_SPEED}")
    if abs(m.wz) > MAX_YAW_RATE:
        raise MessageError(f"yaw rate {m.wz:.2f} rad/s exceeds {MAX_YAW_RATE}")


def _validate_gait_phase(m) -> None:
    _need_len("legs", m.legs, N_LEGS)


def _validate_reflex(m) -> None:
    if m.leg >= N_LEGS:
        raise MessageError(f"leg {m.leg} does not exist (0..5)")


def _validate_image(m) -> None:
    if m.format not in ("jpeg", "png", "webp"):
        raise MessageError(f"image format {m.format!r} is not jpeg, png or webp")
    if not m.data:
        raise MessageError("image has no data")


def _validate_obstacles(m) -> None:
    n = len(m.edge_x)
    for name in ("edge_y", "edge_hit", "edge_height"):
        _need_len(name, getattr(m, name), n, allow_empty=name == "edge_height")


MAX_GRID_CELLS = 1 << 20  # a planner's map larger than this is not one


def _validate_grid(m) -> None:
    if not m.resolution > 0:
        raise MessageError(f"resolution {m.resolution} m is not positive")
    if m.width * m.height > MAX_GRID_CELLS:
        raise MessageError(f"{m.width} x {m.height} cells exceed {MAX_GRID_CELLS}")
    _need_len("occupancy", m.occupancy, m.width * m.height)
    _need_len("climbable", m.climbable, m.width * m.height, allow_empty=True)


_VALIDATORS = {
    "ragno.JointCommand": _validate_joint_command,
    "ragno.JointState": _validate_joint_state,
    "ragno.FootContacts": _validate_contacts,
    "ragno.VelocityCommand": _validate_velocity,
    "ragno.GaitPhase": _validate_gait_phase,
    "ragno.ReflexEvent": _validate_reflex,
    "foxglove.CompressedImage": _validate_image,
    "ragno.Obstacles": _validate_obstacles,
    "ragno.OccupancyGrid": _validate_grid,
}


# Types whose validator rejects every non-finite float they hold (these fields, their
# only floating-point ones), so the generic walk would only check them a second time.
_FINITE_BY_VALIDATOR = {"ragno.JointCommand": ("position",)}
_RULES: dict = {}  # descriptor -> (needs a header, the finite walk, its validator)


def validate(msg: Message) -> None:
    """Raise MessageError if `msg` breaks the contract of its type."""
    desc = msg.DESCRIPTOR
    rules = _RULES.get(desc)
    if rules is None:
        type_name = desc.full_name
        floats = tuple(name for name, *_ in _plan(desc))
        rules = _RULES[desc] = (
            type_name.startswith("ragno.") and "header" in desc.fields_by_name,
            floats != _FINITE_BY_VALIDATOR.get(type_name),
            _VALIDATORS.get(type_name),
        )
    needs_header, walk, check = rules
    try:
        if needs_header and not msg.HasField("header"):
            raise MessageError("missing field header")
        if walk:
            _check_finite(msg)
        if check:
            check(msg)
    except MessageError as exc:
        raise MessageError(exc.reason, exc.key, desc.full_name) from None


def check_size(spec: KeySpec, size: int, key: str = "") -> None:
    """MessageError when a payload of `size` bytes exceeds the key's max_bytes (keys.yaml):
    receivers check before copying or parsing it, which would cost memory a flood keeps."""
    if spec.max_bytes and size > spec.max_bytes:
        raise MessageError(
            f"{size} bytes, more than the key's {spec.max_bytes} (max_bytes, keys.yaml)",
            key,
            spec.type_name,
        )


def decode(spec: KeySpec | str, payload: bytes, key: str = "") -> Message:
    """Bytes -> validated message of the key's type; MessageError names what is wrong."""
    type_name = spec if isinstance(spec, str) else spec.type_name
    if not isinstance(spec, str):
        check_size(spec, len(payload), key)
    cls = message_class(type_name)
    msg = cls()
    try:
        msg.ParseFromString(bytes(payload))
    except (DecodeError, RuntimeError, ValueError) as exc:
        raise MessageError(f"cannot parse ({exc})", key, type_name) from None
    try:
        validate(msg)
    except MessageError as exc:
        raise MessageError(exc.reason, key, type_name) from None
    return msg


def encode(msg: Message) -> bytes:
    """Validated message -> bytes. Refuses to send what a receiver would reject."""
    validate(msg)
    return msg.SerializeToString()
