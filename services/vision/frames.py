"""The vision service's frame step: a camera/image message in, a vision/obstacles message out."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import cv2
import numpy as np
from ragno.services.vision.detect import CameraModel, DetectParams, FloorMemory, detect_frame

from ragno.msgs import CompressedImage, Obstacle, Obstacles
from ragno.nav.vo import Ground
from ragno.robot import kinematics
from ragno.robot.geometry import ROBOT

if TYPE_CHECKING:
    from ragno.services.vision.main import VisionSettings


def camera_model(width: int, height: int, ground: Ground | None = None) -> CameraModel:
    """The front camera of ragno.robot.geometry over the floor: the floor of the stance feet
    (`ground`: its height under the body and its tilt against the body), or, without one, a
    level floor at the standing body height. On a slope with the body leveled the floor
    ahead rises against the camera (10 deg: the camera looks 5 deg down at it, not 15), and
    a level floor put the sky above the slope's horizon at 0.6-1.5 m: false obstacles.
    The model has no roll: a frame whose floor rolls against the body is turned level
    first (`level_roll`)."""
    cam = ROBOT.camera
    if ground is None:
        ground = Ground(ROBOT.body_height)
    level = kinematics.rpy_matrix(np.array([ground.roll, ground.pitch, 0.0]))
    pos = level @ np.asarray(cam.position)
    return CameraModel(
        width,
        height,
        cam.fovy_deg,
        ground.height + float(pos[2]),
        cam.rpy[1] + ground.pitch,
        float(pos[0]),
    )


ROLL_MIN_RAD = math.radians(0.5)  # less roll than this moves a corner pixel by < 1 px


def level_roll(img: np.ndarray, ground: Ground | None) -> np.ndarray:
    """The frame turned about the optical axis by the floor's roll against the body, so that
    the floor's horizon is level (the camera model has no roll); img itself if the roll is
    below ROLL_MIN_RAD. Across a 10 deg slope with the body leveled the unturned frame put
    the low side's sky at the model's floor distances. The corners are the border's pixels
    repeated (floor below, sky above). The turn is about the optical axis, the floor's roll
    about the body's x: the camera's 15 deg pitch makes them differ by 3 %, left out."""
    if ground is None or abs(ground.roll) < ROLL_MIN_RAD:
        return img
    h, w = img.shape[:2]
    turn = cv2.getRotationMatrix2D((w / 2 - 0.5, h / 2 - 0.5), -math.degrees(ground.roll), 1.0)
    flags, border = cv2.INTER_LINEAR, cv2.BORDER_REPLICATE
    return cv2.warpAffine(img, turn, (w, h), flags=flags, borderMode=border)


def detect_params(cfg: VisionSettings) -> DetectParams:
    return DetectParams(
        floor_strip=cfg.floor_strip,
        threshold=cfg.threshold,
        max_range=cfg.max_range,
        min_width_cols=cfg.min_width_cols,
    )


def ground_points(cam: CameraModel, forward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame (x, y) of the ground points at `forward` m ahead of the camera, one per
    image column: the pinhole ray of the column at the row that sees that distance."""
    cols = np.arange(cam.width, dtype=float)
    right = (cols + 0.5 - cam.width / 2) / cam.focal_px
    down = np.tan(np.arctan2(cam.height_m, forward) - cam.pitch)
    lateral = -right * forward / (math.cos(cam.pitch) - math.sin(cam.pitch) * down)
    return cam.x_offset + forward, lateral


def near_range(cam: CameraModel) -> float:
    """The ground distance ahead of the camera seen by the image's bottom row."""
    return float(cam.row_distance(np.array([cam.height - 1.0]))[0])


class FrameAnalyser:
    """Decodes frames and finds their obstacles, with a camera model per frame size."""

    def __init__(self):
        self.models: dict[tuple[int, int], CameraModel] = {}
        self.floor: FloorMemory | None = None
        self.frames = 0
        self.bad_frames = 0
        self.level_frames = 0  # frames analysed on the level floor (no feet's floor known)

    def decode(self, msg: CompressedImage) -> np.ndarray | None:
        """The frame's BGR pixels; None (counted) if it does not decode."""
        img = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            self.bad_frames += 1
        return img

    def obstacles(
        self,
        msg: CompressedImage,
        params: DetectParams,
        img: np.ndarray | None = None,
        ground: Ground | None = None,
    ) -> Obstacles | None:
        """The frame's obstacles, stamped with its time; None if it does not decode.
        `ground`: the floor under the body (the stance feet's); None: a level floor."""
        img = self.decode(msg) if img is None else img
        if img is None:
            return None
        h, w = img.shape[:2]
        if ground is None:
            self.level_frames += 1
            cam = self.models.setdefault((w, h), camera_model(w, h))
        else:
            cam = camera_model(w, h, ground)
            img = level_roll(img, ground)
        if self.floor is None:
            self.floor = FloorMemory(params.threshold / 2)
        frame = detect_frame(img, cam, params, self.floor)
        ex, ey = ground_points(cam, frame.free)
        out = Obstacles(
            free_bearing=frame.free_bearing,
            obstacles=[
                Obstacle(
                    x=d.x,
                    y=d.y,
                    width=d.width,
                    distance=d.distance,
                    bearing=d.bearing,
                    confidence=d.confidence,
                    height=d.height,
                )
                for d in frame.detections
            ],
            edge_x=ex.tolist(),
            edge_y=ey.tolist(),
            edge_hit=(frame.free < params.max_range).tolist(),
            edge_height=frame.heights.tolist(),
            near_range=near_range(cam),
        )
        out.header.stamp.CopyFrom(msg.timestamp)
        out.header.frame_id = "body"
        self.frames += 1
        return out
