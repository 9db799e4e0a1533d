"""Message classes of the stack: generated ragno.* protobufs and Foxglove's well-known types."""

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

from ragno.msgs.common_pb2 import GaitType, Header, LegMode
from ragno.msgs.control_pb2 import (
    GaitCommand,
    GaitParams,
    GaitPhase,
    LegPhase,
    ReflexEvent,
    VelocityCommand,
)
from ragno.msgs.perception_pb2 import Obstacle, Obstacles, OccupancyGrid, Path, Waypoint
from ragno.msgs.robot_pb2 import (
    BodyPose,
    Clock,
    FootContacts,
    Imu,
    JointCommand,
    JointState,
    LockstepAck,
)
from ragno.msgs.system_pb2 import Health

MESSAGE_TYPES = {
    cls.DESCRIPTOR.full_name: cls
    for cls in (
        Header,
        JointCommand,
        JointState,
        FootContacts,
        Imu,
        BodyPose,
        Clock,
        LockstepAck,
        VelocityCommand,
        GaitParams,
        GaitCommand,
        LegPhase,
        GaitPhase,
        ReflexEvent,
        Obstacle,
        Obstacles,
        OccupancyGrid,
        Waypoint,
        Path,
        Health,
        CompressedImage,
        FrameTransform,
        FrameTransforms,
        Log,
        PoseInFrame,
    )
}

__all__ = [
    "MESSAGE_TYPES",
    "Header",
    "GaitType",
    "LegMode",
    "JointCommand",
    "JointState",
    "FootContacts",
    "Imu",
    "BodyPose",
    "Clock",
    "LockstepAck",
    "VelocityCommand",
    "GaitParams",
    "GaitCommand",
    "LegPhase",
    "GaitPhase",
    "ReflexEvent",
    "Obstacle",
    "Obstacles",
    "OccupancyGrid",
    "Waypoint",
    "Path",
    "Health",
    "CompressedImage",
    "FrameTransform",
    "FrameTransforms",
    "Log",
    "PoseInFrame",
]
