import datetime

from google.protobuf import timestamp_pb2 as _timestamp_pb2
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class GaitType(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    GAIT_UNSPECIFIED: _ClassVar[GaitType]
    GAIT_TRIPOD: _ClassVar[GaitType]
    GAIT_WAVE: _ClassVar[GaitType]
    GAIT_RIPPLE: _ClassVar[GaitType]
    GAIT_AUTO: _ClassVar[GaitType]

class LegMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    LEG_MODE_STANCE: _ClassVar[LegMode]
    LEG_MODE_SWING: _ClassVar[LegMode]
    LEG_MODE_RELEASE: _ClassVar[LegMode]
GAIT_UNSPECIFIED: GaitType
GAIT_TRIPOD: GaitType
GAIT_WAVE: GaitType
GAIT_RIPPLE: GaitType
GAIT_AUTO: GaitType
LEG_MODE_STANCE: LegMode
LEG_MODE_SWING: LegMode
LEG_MODE_RELEASE: LegMode

class Header(_message.Message):
    __slots__ = ("stamp", "seq", "frame_id")
    STAMP_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    FRAME_ID_FIELD_NUMBER: _ClassVar[int]
    stamp: _timestamp_pb2.Timestamp
    seq: int
    frame_id: str
    def __init__(self, stamp: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., seq: _Optional[int] = ..., frame_id: _Optional[str] = ...) -> None: ...
