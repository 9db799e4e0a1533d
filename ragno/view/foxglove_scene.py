"""The robot as Foxglove messages: /tf, /body_pose, /scene, derived from the stack's state.

From truth/pose (or state/odometry when there is no ground truth), state/joints and
state/contacts: the body and every leg link as foxglove.FrameTransforms, the body pose
as foxglove.PoseInFrame, and the robot drawn as a foxglove.SceneUpdate (body box, legs,
feet coloured by contact, support polygon). Topics start with "/" so they can never be
Zenoh keys: replay skips them. Stamps are the stamps of the messages they come from.
The recorder writes them to MCAP (services/recorder), `ragno foxglove` serves them live.
"""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive

from ragno.msgs import FrameTransform, FrameTransforms, PoseInFrame, keys
from ragno.robot.geometry import ROBOT
from ragno.view import geometry as geo

TF, BODY_POSE, SCENE = "/tf", "/body_pose", "/scene"
TOPICS = (TF, BODY_POSE, SCENE)
INPUTS = (keys.TRUTH_POSE, keys.STATE_ODOM, keys.STATE_JOINTS, keys.STATE_CONTACTS)


def _frame_transform(
    parent: str, child: str, t: np.ndarray, stamp_ns: int, quat=None
) -> FrameTransform:
    ft = FrameTransform(parent_frame_id=parent, child_frame_id=child)
    ft.timestamp.FromNanoseconds(stamp_ns)
    x, y, z = t[:3, 3].tolist()
    ft.translation.x, ft.translation.y, ft.translation.z = x, y, z
    qx, qy, qz, qw = (geo.quat_xyzw(t[:3, :3]) if quat is None else quat).tolist()
    ft.rotation.x, ft.rotation.y, ft.rotation.z, ft.rotation.w = qx, qy, qz, qw
    return ft


def pose_messages(pose, stamp_ns: int) -> tuple[FrameTransforms, PoseInFrame]:
    """world <- body as a transform and as a pose."""
    from ragno.robot.kinematics import body_transform

    t = body_transform(pose)
    tf = FrameTransforms(transforms=[_frame_transform(geo.WORLD, geo.BODY, t, stamp_ns)])
    p = PoseInFrame(frame_id=geo.WORLD)
    p.timestamp.FromNanoseconds(stamp_ns)
    tr, q = tf.transforms[0].translation, tf.transforms[0].rotation
    p.pose.position.x, p.pose.position.y, p.pose.position.z = tr.x, tr.y, tr.z
    p.pose.orientation.x, p.pose.orientation.y = q.x, q.y
    p.pose.orientation.z, p.pose.orientation.w = q.z, q.w
    return tf, p


_CAMERA = geo.camera_transform()


def leg_transforms(q18, stamp_ns: int, chain=None) -> FrameTransforms:
    """body <- leg bases <- coxa <- femur <- tibia <- foot of all legs, and body <- camera."""
    links = geo.leg_link_transforms(q18, chain) + [(geo.BODY, geo.CAMERA, _CAMERA)]
    quats = geo.quats_xyzw(np.stack([t[:3, :3] for _, _, t in links]))
    out = FrameTransforms()
    out.transforms.extend(
        _frame_transform(parent, child, t, stamp_ns, q)
        for (parent, child, t), q in zip(links, quats, strict=True)
    )
    return out


def _color(rgba) -> Color:
    r, g, b, a = (float(v) / 255.0 for v in rgba)
    return Color(r=r, g=g, b=b, a=a)


def _pt(p) -> Point3:
    return Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def scene(q18, contact, pose, stamp_ns: int, pts=None) -> SceneUpdate:
    """The robot in its body frame, and the support polygon in the world frame."""
    su = SceneUpdate()
    robot = su.entities.add(frame_id=geo.BODY, id="robot", frame_locked=True)
    robot.timestamp.FromNanoseconds(stamp_ns)
    sx, sy, sz = ROBOT.body_size
    robot.cubes.append(CubePrimitive(color=_color((90, 110, 140, 200))))
    robot.cubes[0].size.x, robot.cubes[0].size.y, robot.cubes[0].size.z = sx, sy, sz
    robot.cubes[0].pose.orientation.w = 1.0
    pts = geo.legs_body(q18) if pts is None else pts
    legs = LinePrimitive(
        type=LinePrimitive.LINE_LIST, thickness=0.008, color=_color((220, 170, 60, 255))
    )
    legs.pose.orientation.w = 1.0
    for leg in pts:
        for j in range(3):
            legs.points.extend([_pt(leg[j]), _pt(leg[j + 1])])
    robot.lines.append(legs)
    colors = geo.foot_colors(contact)
    for i in range(6):
        s = SpherePrimitive(color=_color(colors[i]))
        s.pose.position.x, s.pose.position.y, s.pose.position.z = (float(v) for v in pts[i, 3])
        s.pose.orientation.w = 1.0
        s.size.x = s.size.y = s.size.z = 2 * ROBOT.foot_radius
        robot.spheres.append(s)
    if pose is not None and contact is not None:
        loop = geo.support_polygon_world(pose, q18, contact, pts)
        if len(loop) >= 2:
            poly = su.entities.add(frame_id=geo.WORLD, id="support_polygon")
            poly.timestamp.FromNanoseconds(stamp_ns)
            line = LinePrimitive(
                type=LinePrimitive.LINE_STRIP, thickness=0.004, color=_color((40, 200, 60, 255))
            )
            line.pose.orientation.w = 1.0
            line.points.extend(_pt(p) for p in loop)
            poly.lines.append(line)
    return su


class Deriver:
    """Feeds on recorded messages, returns the derived (topic, message) to write.

    Rate limited (`max_hz` for /tf and /body_pose, half that for the heavier /scene; a
    token bucket on the receive clock, so delivery jitter at the nominal rate passes) so
    that a burst of joint states costs the writer bounded time.
    """

    BURST = 5.0

    def __init__(self, max_hz: float = 50.0):
        self.rate = max_hz
        self.pose = None
        self.truth_seen = False
        self.contact = None
        self._bucket: dict[str, tuple[float, int]] = {}

    def _due(self, name: str, log_ns: int, rate: float | None = None) -> bool:
        rate = self.rate if rate is None else rate
        if rate <= 0:
            return True
        tokens, last = self._bucket.get(name, (self.BURST, log_ns))
        tokens = min(self.BURST, tokens + (log_ns - last) * 1e-9 * rate)
        ok = tokens >= 1.0
        self._bucket[name] = (tokens - 1.0 if ok else tokens, log_ns)
        return ok

    def feed(self, spec, msg, log_ns: int, stamp_ns: int) -> list[tuple[str, object]]:
        if spec is keys.TRUTH_POSE or (spec is keys.STATE_ODOM and not self.truth_seen):
            self.truth_seen |= spec is keys.TRUTH_POSE
            self.pose = geo.pose6(msg.x, msg.y, msg.z, msg.roll, msg.pitch, msg.yaw)
            if not self._due("pose", log_ns):
                return []
            tf, p = pose_messages(self.pose, stamp_ns)
            return [(TF, tf), (BODY_POSE, p)]
        if spec is keys.STATE_CONTACTS:
            if len(msg.contact) == 6:
                self.contact = np.array(msg.contact, dtype=bool)
            return []
        if spec is keys.STATE_JOINTS and len(msg.position) == 18:
            if not self._due("joints", log_ns):
                return []
            q = np.array(msg.position, dtype=float)
            chain = geo.leg_chain(q)
            out: list[tuple[str, object]] = [(TF, leg_transforms(q, stamp_ns, chain))]
            if self._due("scene", log_ns, self.rate / 2):
                out.append(
                    (SCENE, scene(q, self.contact, self.pose, stamp_ns, geo.legs_body(q, chain)))
                )
            return out
        return []
