"""The vision service (layer 2): camera/image -> vision/obstacles (distance, bearing, free direction)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from ragno.services.vision.detect import CameraModel, DetectParams, detect

from ragno.config import Settings, param
from ragno.msgs import CompressedImage, Obstacle, Obstacles, keys
from ragno.robot.geometry import ROBOT
from ragno.runtime.node import Node, NodeOptions
from ragno.runtime.service import entry


@dataclass
class VisionSettings(Settings):
    threshold: float = param(18.0, min=1.0, max=200.0, help="Lab distance that is not floor")
    max_range: float = param(1.5, min=0.1, max=20.0, help="m; farther is free")
    floor_strip: float = param(0.12, min=0.02, max=0.5, help="bottom image fraction = floor")
    min_width_cols: int = param(4, min=1, max=200, help="narrower detections are noise")


def camera_model(width: int, height: int) -> CameraModel:
    """The front camera of ragno.robot.geometry, at the standing body height."""
    cam = ROBOT.camera
    return CameraModel(
        width,
        height,
        cam.fovy_deg,
        ROBOT.body_height + cam.position[2],
        cam.rpy[1],
        cam.position[0],
    )


def main(cfg: VisionSettings, opts: NodeOptions) -> int:
    with Node("vision", opts, params=cfg) as node:
        pub = node.publisher(keys.OBSTACLES)
        stats = {"frames": 0, "bad_frames": 0}
        node.add_stat("frames", lambda: stats["frames"])
        node.add_stat("bad_frames", lambda: stats["bad_frames"])
        models: dict[tuple[int, int], CameraModel] = {}

        def on_image(msg: CompressedImage) -> None:
            img = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
            if img is None:
                stats["bad_frames"] += 1
                node.log.warning(
                    "camera frame %d bytes (%s) does not decode", len(msg.data), msg.format
                )
                return
            h, w = img.shape[:2]
            cam = models.setdefault((w, h), camera_model(w, h))
            c = node.params
            found, free_bearing, _ = detect(
                img,
                cam,
                DetectParams(
                    floor_strip=c.floor_strip,
                    threshold=c.threshold,
                    max_range=c.max_range,
                    min_width_cols=c.min_width_cols,
                ),
            )
            out = Obstacles(
                free_bearing=free_bearing,
                obstacles=[
                    Obstacle(
                        x=d.x,
                        y=d.y,
                        width=d.width,
                        distance=d.distance,
                        bearing=d.bearing,
                        confidence=d.confidence,
                    )
                    for d in found
                ],
            )
            out.header.stamp.CopyFrom(msg.timestamp)
            out.header.frame_id = "body"
            pub.put(out)
            stats["frames"] += 1

        node.subscribe(keys.CAMERA_IMAGE, on_image)
        node.spin()
    return 0


register, run = entry("vision", VisionSettings, main)
