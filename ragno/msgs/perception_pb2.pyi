from ragno.msgs import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Obstacle(_message.Message):
    __slots__ = ("x", "y", "width", "distance", "bearing", "confidence", "height")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_FIELD_NUMBER: _ClassVar[int]
    BEARING_FIELD_NUMBER: _ClassVar[int]
    CONFIDENCE_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    width: float
    distance: float
    bearing: float
    confidence: float
    height: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., width: _Optional[float] = ..., distance: _Optional[float] = ..., bearing: _Optional[float] = ..., confidence: _Optional[float] = ..., height: _Optional[float] = ...) -> None: ...

class Obstacles(_message.Message):
    __slots__ = ("header", "obstacles", "free_bearing", "edge_x", "edge_y", "edge_hit", "edge_height", "near_range")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    FREE_BEARING_FIELD_NUMBER: _ClassVar[int]
    EDGE_X_FIELD_NUMBER: _ClassVar[int]
    EDGE_Y_FIELD_NUMBER: _ClassVar[int]
    EDGE_HIT_FIELD_NUMBER: _ClassVar[int]
    EDGE_HEIGHT_FIELD_NUMBER: _ClassVar[int]
    NEAR_RANGE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    obstacles: _containers.RepeatedCompositeFieldContainer[Obstacle]
    free_bearing: float
    edge_x: _containers.RepeatedScalarFieldContainer[float]
    edge_y: _containers.RepeatedScalarFieldContainer[float]
    edge_hit: _containers.RepeatedScalarFieldContainer[bool]
    edge_height: _containers.RepeatedScalarFieldContainer[float]
    near_range: float
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., obstacles: _Optional[_Iterable[_Union[Obstacle, _Mapping]]] = ..., free_bearing: _Optional[float] = ..., edge_x: _Optional[_Iterable[float]] = ..., edge_y: _Optional[_Iterable[float]] = ..., edge_hit: _Optional[_Iterable[bool]] = ..., edge_height: _Optional[_Iterable[float]] = ..., near_range: _Optional[float] = ...) -> None: ...

class OccupancyGrid(_message.Message):
    __slots__ = ("header", "frame_id", "resolution", "width", "height", "origin_x", "origin_y", "occupancy", "climbable")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    FRAME_ID_FIELD_NUMBER: _ClassVar[int]
    RESOLUTION_FIELD_NUMBER: _ClassVar[int]
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    ORIGIN_X_FIELD_NUMBER: _ClassVar[int]
    ORIGIN_Y_FIELD_NUMBER: _ClassVar[int]
    OCCUPANCY_FIELD_NUMBER: _ClassVar[int]
    CLIMBABLE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    frame_id: str
    resolution: float
    width: int
    height: int
    origin_x: float
    origin_y: float
    occupancy: bytes
    climbable: bytes
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., frame_id: _Optional[str] = ..., resolution: _Optional[float] = ..., width: _Optional[int] = ..., height: _Optional[int] = ..., origin_x: _Optional[float] = ..., origin_y: _Optional[float] = ..., occupancy: _Optional[bytes] = ..., climbable: _Optional[bytes] = ...) -> None: ...

class Waypoint(_message.Message):
    __slots__ = ("x", "y", "yaw")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    YAW_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    yaw: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., yaw: _Optional[float] = ...) -> None: ...

class Path(_message.Message):
    __slots__ = ("header", "waypoints", "frame_id")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    WAYPOINTS_FIELD_NUMBER: _ClassVar[int]
    FRAME_ID_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    waypoints: _containers.RepeatedCompositeFieldContainer[Waypoint]
    frame_id: str
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., waypoints: _Optional[_Iterable[_Union[Waypoint, _Mapping]]] = ..., frame_id: _Optional[str] = ...) -> None: ...
