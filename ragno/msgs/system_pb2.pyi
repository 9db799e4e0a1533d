from ragno.msgs import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Health(_message.Message):
    __slots__ = ("header", "service", "state", "detail", "stats", "rejected", "uptime")
    class State(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        STATE_UNSPECIFIED: _ClassVar[Health.State]
        STATE_STARTING: _ClassVar[Health.State]
        STATE_OK: _ClassVar[Health.State]
        STATE_DEGRADED: _ClassVar[Health.State]
        STATE_ERROR: _ClassVar[Health.State]
        STATE_STOPPING: _ClassVar[Health.State]
    STATE_UNSPECIFIED: Health.State
    STATE_STARTING: Health.State
    STATE_OK: Health.State
    STATE_DEGRADED: Health.State
    STATE_ERROR: Health.State
    STATE_STOPPING: Health.State
    class StatsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    class RejectedEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    STATS_FIELD_NUMBER: _ClassVar[int]
    REJECTED_FIELD_NUMBER: _ClassVar[int]
    UPTIME_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    service: str
    state: Health.State
    detail: str
    stats: _containers.ScalarMap[str, float]
    rejected: _containers.ScalarMap[str, int]
    uptime: float
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., service: _Optional[str] = ..., state: _Optional[_Union[Health.State, str]] = ..., detail: _Optional[str] = ..., stats: _Optional[_Mapping[str, float]] = ..., rejected: _Optional[_Mapping[str, int]] = ..., uptime: _Optional[float] = ...) -> None: ...
