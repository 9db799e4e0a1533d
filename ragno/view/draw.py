"""Pure drawing for the live view: the stack's messages -> rerun archetypes by entity path.

`ViewModel.handle(spec, msg)` keeps the latest state (joints, contacts, pose, path walked)
and returns what to log — a list of `Draw(path, archetype, static)` — without touching a
recording, so it is unit-tested without a viewer; `ragno.view.live` logs the result. Entity
tree (world is z up, the robot's body frame is x forward, y left):

    world/robot            Transform3D world <- body (truth/pose, else state/odometry)
    world/robot/body       Boxes3D   world/robot/legs  Capsules3D (18 links)
    world/robot/feet       Points3D coloured by contact (green), air (grey), blocked (red)
    world/support_polygon  LineStrips3D    world/com  Points3D (green: stable)
    world/path/truth/<n>, world/path/odometry/<n>   LineStrips3D, pieces of the path walked
    world/path/planned     LineStrips3D (planner/path)
    world/map              Points3D, the planner's occupied cells (red; yellow: climbable)
    world/robot/camera     Transform3D body <- camera (static)
    world/robot/camera/image  Pinhole + EncodedImage: the frame in 2D and as a frustum in 3D
    plots/joints/<leg>, plots/imu/*, plots/stability/*   Scalars
    logs/<service>         TextLog
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rerun as rr

from ragno.msgs import keys
from ragno.msgs.stamps import time_s
from ragno.robot.geometry import LEG_NAMES, ROBOT, SIDES
from ragno.view import geometry as geo

LEFT, RIGHT, BLOCKED = (70, 130, 220, 255), (230, 150, 50, 255), (230, 40, 40, 255)
PATH_MIN_STEP = 0.005  # m between stored path points
PATH_SEGMENT = 200  # points per logged path piece (see ViewModel._pose)
_LOG_LEVELS = {1: "DEBUG", 2: "INFO", 3: "WARN", 4: "ERROR", 5: "CRITICAL"}


@dataclass
class Draw:
    path: str
    archetype: Any
    static: bool = False


CAMERA_IMAGE = "world/robot/camera/image"


def camera_pinhole(width: int, height: int) -> rr.Pinhole:
    """The front camera's intrinsics; its frame is x forward, y left, z up (FLU)."""
    return rr.Pinhole(
        fov_y=math.radians(ROBOT.camera.fovy_deg),
        aspect_ratio=width / height,
        resolution=[width, height],
        camera_xyz=rr.ViewCoordinates.FLU,
        image_plane_distance=0.08,
    )


def static_scene() -> list[Draw]:
    """What never changes: axes convention, body box, camera mount, plot series names."""
    sx, sy, sz = ROBOT.body_size
    cam = geo.camera_transform()
    out = [
        Draw("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, True),
        Draw(
            "world/robot/body",
            rr.Boxes3D(half_sizes=[[sx / 2, sy / 2, sz / 2]], colors=[(90, 110, 140, 255)]),
            True,
        ),
        Draw(
            "world/robot/camera",
            rr.Transform3D(
                translation=cam[:3, 3], quaternion=rr.Quaternion(xyzw=geo.quat_xyzw(cam[:3, :3]))
            ),
            True,
        ),
        Draw(CAMERA_IMAGE, camera_pinhole(ROBOT.camera.width, ROBOT.camera.height), True),
    ]
    for leg in LEG_NAMES:
        out.append(
            Draw(
                f"plots/joints/{leg}",
                rr.SeriesLines(names=[f"{leg} coxa", f"{leg} femur", f"{leg} tibia"]),
                True,
            )
        )
    out += [
        Draw("plots/imu/accel", rr.SeriesLines(names=["accel x", "accel y"]), True),
        Draw("plots/imu/tilt", rr.SeriesLines(names=["roll", "pitch"]), True),
        Draw("plots/imu/gyro_z", rr.SeriesLines(names=["gyro z"]), True),
        Draw("plots/stability/margin", rr.SeriesLines(names=["static margin (m)"]), True),
        Draw("plots/stability/gait_margin", rr.SeriesLines(names=["gait's margin (m)"]), True),
    ]
    return out


def body_transform(pose) -> rr.Transform3D:
    t, q = geo.body_tf(pose)
    return rr.Transform3D(translation=t, quaternion=rr.Quaternion(xyzw=q))


def leg_capsules(q18, blocked=None) -> rr.Capsules3D:
    """The 18 links as capsules in the body frame (radius = the collision radius)."""
    c = geo.capsules(q18)
    quats = [geo.quat_z_to(v) for v in c["vectors"]]
    colors = []
    for i, side in enumerate(SIDES):
        col = (
            BLOCKED
            if blocked is not None and len(blocked) == 6 and blocked[i]
            else (LEFT if side == "left" else RIGHT)
        )
        colors += [col] * 3
    return rr.Capsules3D(
        lengths=c["lengths"],
        radii=c["radii"],
        translations=c["starts"],
        quaternions=[rr.Quaternion(xyzw=q) for q in quats],
        colors=colors,
    )


def feet_points(q18, contact=None, blocked=None) -> rr.Points3D:
    feet = geo.legs_body(q18)[:, 3, :]
    return rr.Points3D(
        feet,
        radii=ROBOT.foot_radius * 1.3,
        colors=geo.foot_colors(contact, blocked),
        labels=list(LEG_NAMES),
    )


def support_draws(pose, q18, contact) -> list[Draw]:
    """Support polygon, CoM ground point (green inside, red outside) and the margin plot."""
    loop = geo.support_polygon_world(pose, q18, contact)
    com, margin = geo.com_and_margin(pose, q18, contact)
    ground_z = float(np.mean(loop[:, 2])) if len(loop) else 0.0
    stable = math.isfinite(margin) and margin > 0
    out = [
        Draw(
            "world/support_polygon",
            rr.LineStrips3D(
                [loop] if len(loop) >= 2 else [], radii=0.002, colors=[(40, 200, 60, 255)]
            ),
        ),
        Draw(
            "world/com",
            rr.Points3D(
                [[com[0], com[1], ground_z]],
                radii=0.006,
                colors=[(40, 200, 60, 255) if stable else (230, 40, 40, 255)],
            ),
        ),
    ]
    if math.isfinite(margin):
        out.append(Draw("plots/stability/margin", rr.Scalars([margin])))
    return out


def joint_scalars(q18) -> list[Draw]:
    q = np.asarray(q18, dtype=float).reshape(6, 3)
    return [Draw(f"plots/joints/{leg}", rr.Scalars(q[i])) for i, leg in enumerate(LEG_NAMES)]


def imu_scalars(m) -> list[Draw]:
    return [
        Draw("plots/imu/accel", rr.Scalars([m.accel_x, m.accel_y])),
        Draw("plots/imu/tilt", rr.Scalars([m.roll, m.pitch])),
        Draw("plots/imu/gyro_z", rr.Scalars([m.gyro_z])),
    ]


def image(m) -> rr.EncodedImage:
    media = {"jpeg": "image/jpeg", "png": "image/png", "webp": "image/webp"}.get(m.format)
    return rr.EncodedImage(contents=bytes(m.data), media_type=media)


def _image_size(m) -> tuple[int, int] | None:
    """(width, height) from the encoded header (PIL reads it lazily), for the pinhole."""
    try:
        import io

        from PIL import Image

        with Image.open(io.BytesIO(m.data)) as im:
            return im.size
    except Exception:  # noqa: BLE001 - a frame we cannot size still gets drawn
        return None


MAP_OCCUPIED = 127  # planner/map bytes above this (p > 0.5) are drawn; 255 is unknown
TALL, LOW = (220, 50, 40, 255), (230, 200, 40, 255)


def map_points(msg) -> rr.Points3D:
    """planner/map's occupied cells as points on the ground, a cell wide."""
    occ = np.frombuffer(msg.occupancy, np.uint8).reshape(msg.height, msg.width)
    rows, cols = np.nonzero((occ > MAP_OCCUPIED) & (occ != 255))
    res = msg.resolution
    pts = np.column_stack(
        [
            msg.origin_x + (cols + 0.5) * res,
            msg.origin_y + (rows + 0.5) * res,
            np.full(len(rows), 0.005),
        ]
    )
    low = np.zeros(len(rows), bool)
    if len(msg.climbable) == msg.width * msg.height:
        low = np.frombuffer(msg.climbable, np.uint8).reshape(msg.height, msg.width)[rows, cols] > 0
    colors = np.where(low[:, None], LOW, TALL)
    return rr.Points3D(pts, colors=colors, radii=res / 2)


def path_strip(points, color) -> rr.LineStrips3D:
    return rr.LineStrips3D(
        [np.asarray(points)] if len(points) >= 2 else [], radii=0.0015, colors=[color]
    )


@dataclass
class ViewModel:
    """The latest robot state and what each new message changes in the drawing."""

    max_3d_hz: float = 30.0
    q: np.ndarray | None = None
    contact: np.ndarray | None = None
    blocked: np.ndarray | None = None
    pose: np.ndarray | None = None
    truth_seen: bool = False
    image_size: tuple[int, int] | None = None
    paths: dict[str, list] = field(default_factory=lambda: {"truth": [], "odometry": []})
    pieces: dict[str, int] = field(default_factory=lambda: {"truth": 0, "odometry": 0})
    _last_3d: float = -math.inf

    def handle(self, spec, msg, t: float | None = None, service: str = "") -> list[Draw]:
        """Draws for one validated message; `t` = its stamp (the timeline), s."""
        t = time_s(msg) if t is None else t
        if spec is keys.STATE_JOINTS:
            self.q = np.array(msg.position, dtype=float)
            if len(msg.blocked) == 6:
                self.blocked = np.array(msg.blocked, dtype=bool)
            return joint_scalars(self.q) + self._robot(t)
        if spec is keys.STATE_CONTACTS:
            self.contact = np.array(msg.contact, dtype=bool)
            return self._robot(t)
        if spec is keys.STATE_IMU:
            return imu_scalars(msg)
        if spec in (keys.TRUTH_POSE, keys.STATE_ODOM):
            return self._pose(spec, msg)
        if spec is keys.CAMERA_IMAGE:
            out = [Draw(CAMERA_IMAGE, image(msg))]
            size = _image_size(msg)  # reads the header only, not the pixels
            if size is not None and size != (
                self.image_size or (ROBOT.camera.width, ROBOT.camera.height)
            ):
                out.append(Draw(CAMERA_IMAGE, camera_pinhole(*size), True))
            if size is not None:
                self.image_size = size
            return out
        if spec is keys.GAIT_PHASE:
            return [Draw("plots/stability/gait_margin", rr.Scalars([msg.stability_margin]))]
        if spec is keys.PATH:
            pts = [[w.x, w.y, 0.0] for w in msg.waypoints]
            return [Draw("world/path/planned", path_strip(pts, (200, 80, 200, 255)))]
        if spec is keys.MAP:
            return [Draw("world/map", map_points(msg))]
        if spec is keys.LOG:
            return [
                Draw(
                    f"logs/{service or msg.name or 'unknown'}",
                    rr.TextLog(msg.message, level=_LOG_LEVELS.get(msg.level, "INFO")),
                )
            ]
        return []

    def _pose(self, spec, msg) -> list[Draw]:
        truth = spec is keys.TRUTH_POSE
        pose = geo.pose6(msg.x, msg.y, msg.z, msg.roll, msg.pitch, msg.yaw)
        name = "truth" if truth else "odometry"
        path = self.paths[name]
        out = []
        if not path or math.dist(path[-1][:2], pose[:2]) >= PATH_MIN_STEP:
            # The path goes out in pieces of PATH_SEGMENT points, each its own entity, so a
            # long walk costs O(points) to log, not O(points^2); old pieces stay visible.
            if len(path) >= PATH_SEGMENT:
                self.pieces[name] += 1
                del path[:-1]  # the new piece starts where the last one ended
            path.append([pose[0], pose[1], max(0.0, pose[2] - ROBOT.body_height)])
            out.append(
                Draw(
                    f"world/path/{name}/{self.pieces[name]}",
                    path_strip(path, (40, 200, 60, 255) if truth else (230, 150, 50, 255)),
                )
            )
        # The body follows ground truth when there is any (sim), else odometry (robot).
        if truth or not self.truth_seen:
            self.truth_seen |= truth
            self.pose = pose
            out.append(Draw("world/robot", body_transform(pose)))
        return out

    def _robot(self, t: float | None) -> list[Draw]:
        """Legs, feet and support polygon, at most max_3d_hz (stack time)."""
        if self.q is None or len(self.q) != 18:
            return []
        if t is not None and self.max_3d_hz > 0:
            if t - self._last_3d < 1.0 / self.max_3d_hz and t >= self._last_3d:
                return []
            self._last_3d = t
        out = [
            Draw("world/robot/legs", leg_capsules(self.q, self.blocked)),
            Draw("world/robot/feet", feet_points(self.q, self.contact, self.blocked)),
        ]
        if self.pose is not None and self.contact is not None:
            out += support_draws(self.pose, self.q, self.contact)
        return out
