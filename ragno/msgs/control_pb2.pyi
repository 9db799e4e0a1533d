from ragno.msgs import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class VelocityCommand(_message.Message):
    __slots__ = ("header", "vx", "vy", "wz")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    VX_FIELD_NUMBER: _ClassVar[int]
    VY_FIELD_NUMBER: _ClassVar[int]
    WZ_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    vx: float
    vy: float
    wz: float
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., vx: _Optional[float] = ..., vy: _Optional[float] = ..., wz: _Optional[float] = ...) -> None: ...

class GaitParams(_message.Message):
    __slots__ = ("step_height", "stride", "cycle_period", "duty_factor", "body_height", "leveling")
    STEP_HEIGHT_FIELD_NUMBER: _ClassVar[int]
    STRIDE_FIELD_NUMBER: _ClassVar[int]
    CYCLE_PERIOD_FIELD_NUMBER: _ClassVar[int]
    DUTY_FACTOR_FIELD_NUMBER: _ClassVar[int]
    BODY_HEIGHT_FIELD_NUMBER: _ClassVar[int]
    LEVELING_FIELD_NUMBER: _ClassVar[int]
    step_height: float
    stride: float
    cycle_period: float
    duty_factor: float
    body_height: float
    leveling: bool
    def __init__(self, step_height: _Optional[float] = ..., stride: _Optional[float] = ..., cycle_period: _Optional[float] = ..., duty_factor: _Optional[float] = ..., body_height: _Optional[float] = ..., leveling: _Optional[bool] = ...) -> None: ...

class GaitCommand(_message.Message):
    __slots__ = ("header", "gait", "action", "params")
    class Action(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        ACTION_NONE: _ClassVar[GaitCommand.Action]
        ACTION_WALK: _ClassVar[GaitCommand.Action]
        ACTION_STAND: _ClassVar[GaitCommand.Action]
        ACTION_SIT: _ClassVar[GaitCommand.Action]
        ACTION_STOP: _ClassVar[GaitCommand.Action]
    ACTION_NONE: GaitCommand.Action
    ACTION_WALK: GaitCommand.Action
    ACTION_STAND: GaitCommand.Action
    ACTION_SIT: GaitCommand.Action
    ACTION_STOP: GaitCommand.Action
    HEADER_FIELD_NUMBER: _ClassVar[int]
    GAIT_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    PARAMS_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    gait: _common_pb2.GaitType
    action: GaitCommand.Action
    params: GaitParams
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., gait: _Optional[_Union[_common_pb2.GaitType, str]] = ..., action: _Optional[_Union[GaitCommand.Action, str]] = ..., params: _Optional[_Union[GaitParams, _Mapping]] = ...) -> None: ...

class LegPhase(_message.Message):
    __slots__ = ("swing", "phase", "touchdown_in")
    SWING_FIELD_NUMBER: _ClassVar[int]
    PHASE_FIELD_NUMBER: _ClassVar[int]
    TOUCHDOWN_IN_FIELD_NUMBER: _ClassVar[int]
    swing: bool
    phase: float
    touchdown_in: float
    def __init__(self, swing: _Optional[bool] = ..., phase: _Optional[float] = ..., touchdown_in: _Optional[float] = ...) -> None: ...

class GaitPhase(_message.Message):
    __slots__ = ("header", "gait", "legs", "stability_margin", "transitioning", "clamp_reason", "standing_up")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    GAIT_FIELD_NUMBER: _ClassVar[int]
    LEGS_FIELD_NUMBER: _ClassVar[int]
    STABILITY_MARGIN_FIELD_NUMBER: _ClassVar[int]
    TRANSITIONING_FIELD_NUMBER: _ClassVar[int]
    CLAMP_REASON_FIELD_NUMBER: _ClassVar[int]
    STANDING_UP_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    gait: _common_pb2.GaitType
    legs: _containers.RepeatedCompositeFieldContainer[LegPhase]
    stability_margin: float
    transitioning: bool
    clamp_reason: str
    standing_up: bool
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., gait: _Optional[_Union[_common_pb2.GaitType, str]] = ..., legs: _Optional[_Iterable[_Union[LegPhase, _Mapping]]] = ..., stability_margin: _Optional[float] = ..., transitioning: _Optional[bool] = ..., clamp_reason: _Optional[str] = ..., standing_up: _Optional[bool] = ...) -> None: ...

class ReflexEvent(_message.Message):
    __slots__ = ("header", "leg", "kind", "detail")
    class Kind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        KIND_UNSPECIFIED: _ClassVar[ReflexEvent.Kind]
        KIND_BLOCKED: _ClassVar[ReflexEvent.Kind]
        KIND_RELEASED: _ClassVar[ReflexEvent.Kind]
        KIND_EARLY_CONTACT: _ClassVar[ReflexEvent.Kind]
        KIND_MISSED_CONTACT: _ClassVar[ReflexEvent.Kind]
    KIND_UNSPECIFIED: ReflexEvent.Kind
    KIND_BLOCKED: ReflexEvent.Kind
    KIND_RELEASED: ReflexEvent.Kind
    KIND_EARLY_CONTACT: ReflexEvent.Kind
    KIND_MISSED_CONTACT: ReflexEvent.Kind
    HEADER_FIELD_NUMBER: _ClassVar[int]
    LEG_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    leg: int
    kind: ReflexEvent.Kind
    detail: str
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., leg: _Optional[int] = ..., kind: _Optional[_Union[ReflexEvent.Kind, str]] = ..., detail: _Optional[str] = ...) -> None: ...
