from ragno.msgs import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class JointCommand(_message.Message):
    __slots__ = ("header", "position", "mode", "hold", "relax", "tick")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    HOLD_FIELD_NUMBER: _ClassVar[int]
    RELAX_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    position: _containers.RepeatedScalarFieldContainer[float]
    mode: _containers.RepeatedScalarFieldContainer[_common_pb2.LegMode]
    hold: bool
    relax: bool
    tick: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., position: _Optional[_Iterable[float]] = ..., mode: _Optional[_Iterable[_Union[_common_pb2.LegMode, str]]] = ..., hold: _Optional[bool] = ..., relax: _Optional[bool] = ..., tick: _Optional[int] = ...) -> None: ...

class JointState(_message.Message):
    __slots__ = ("header", "position", "velocity", "effort", "blocked", "watchdog_tripped", "error_flags", "command_seq", "supply_current_a", "commands_rejected")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    EFFORT_FIELD_NUMBER: _ClassVar[int]
    BLOCKED_FIELD_NUMBER: _ClassVar[int]
    WATCHDOG_TRIPPED_FIELD_NUMBER: _ClassVar[int]
    ERROR_FLAGS_FIELD_NUMBER: _ClassVar[int]
    COMMAND_SEQ_FIELD_NUMBER: _ClassVar[int]
    SUPPLY_CURRENT_A_FIELD_NUMBER: _ClassVar[int]
    COMMANDS_REJECTED_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    position: _containers.RepeatedScalarFieldContainer[float]
    velocity: _containers.RepeatedScalarFieldContainer[float]
    effort: _containers.RepeatedScalarFieldContainer[float]
    blocked: _containers.RepeatedScalarFieldContainer[bool]
    watchdog_tripped: bool
    error_flags: int
    command_seq: int
    supply_current_a: float
    commands_rejected: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., position: _Optional[_Iterable[float]] = ..., velocity: _Optional[_Iterable[float]] = ..., effort: _Optional[_Iterable[float]] = ..., blocked: _Optional[_Iterable[bool]] = ..., watchdog_tripped: _Optional[bool] = ..., error_flags: _Optional[int] = ..., command_seq: _Optional[int] = ..., supply_current_a: _Optional[float] = ..., commands_rejected: _Optional[int] = ...) -> None: ...

class FootContacts(_message.Message):
    __slots__ = ("header", "contact", "force")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    CONTACT_FIELD_NUMBER: _ClassVar[int]
    FORCE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    contact: _containers.RepeatedScalarFieldContainer[bool]
    force: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., contact: _Optional[_Iterable[bool]] = ..., force: _Optional[_Iterable[float]] = ...) -> None: ...

class Imu(_message.Message):
    __slots__ = ("header", "accel_x", "accel_y", "gyro_z", "roll", "pitch")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ACCEL_X_FIELD_NUMBER: _ClassVar[int]
    ACCEL_Y_FIELD_NUMBER: _ClassVar[int]
    GYRO_Z_FIELD_NUMBER: _ClassVar[int]
    ROLL_FIELD_NUMBER: _ClassVar[int]
    PITCH_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    accel_x: float
    accel_y: float
    gyro_z: float
    roll: float
    pitch: float
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., accel_x: _Optional[float] = ..., accel_y: _Optional[float] = ..., gyro_z: _Optional[float] = ..., roll: _Optional[float] = ..., pitch: _Optional[float] = ...) -> None: ...

class BodyPose(_message.Message):
    __slots__ = ("header", "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "wz", "source")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    ROLL_FIELD_NUMBER: _ClassVar[int]
    PITCH_FIELD_NUMBER: _ClassVar[int]
    YAW_FIELD_NUMBER: _ClassVar[int]
    VX_FIELD_NUMBER: _ClassVar[int]
    VY_FIELD_NUMBER: _ClassVar[int]
    WZ_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    x: float
    y: float
    z: float
    roll: float
    pitch: float
    yaw: float
    vx: float
    vy: float
    wz: float
    source: str
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ..., roll: _Optional[float] = ..., pitch: _Optional[float] = ..., yaw: _Optional[float] = ..., vx: _Optional[float] = ..., vy: _Optional[float] = ..., wz: _Optional[float] = ..., source: _Optional[str] = ...) -> None: ...

class Clock(_message.Message):
    __slots__ = ("header", "sim_time", "tick", "lockstep", "rtf", "inputs")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    LOCKSTEP_FIELD_NUMBER: _ClassVar[int]
    RTF_FIELD_NUMBER: _ClassVar[int]
    INPUTS_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    sim_time: float
    tick: int
    lockstep: bool
    rtf: float
    inputs: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., sim_time: _Optional[float] = ..., tick: _Optional[int] = ..., lockstep: _Optional[bool] = ..., rtf: _Optional[float] = ..., inputs: _Optional[int] = ...) -> None: ...

class LockstepAck(_message.Message):
    __slots__ = ("header", "party", "until", "sent")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    PARTY_FIELD_NUMBER: _ClassVar[int]
    UNTIL_FIELD_NUMBER: _ClassVar[int]
    SENT_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    party: str
    until: float
    sent: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., party: _Optional[str] = ..., until: _Optional[float] = ..., sent: _Optional[int] = ...) -> None: ...
