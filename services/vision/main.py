"""The vision service (layer 2): camera/image -> vision/obstacles (distance, bearing, free way),
and the visual odometry fused with the legs and the gyro -> state/pose.

Each frame is analysed as it comes (`frames.py`; the detection itself is `detect.py`), and
its floor's motion moves the fused pose on (`pose.py`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
from ragno.services.vision.frames import FrameAnalyser, detect_params
from ragno.services.vision.pose import PoseTracker

from ragno.config import Settings, param
from ragno.msgs import CompressedImage, LockstepAck, keys
from ragno.runtime.node import Node
from ragno.runtime.options import NodeOptions
from ragno.runtime.service import entry


@dataclass
class VisionSettings(Settings):
    threshold: float = param(18.0, min=1.0, max=200.0, help="Lab distance that is not floor")
    max_range: float = param(1.5, min=0.1, max=20.0, help="m; farther is free")
    floor_strip: float = param(0.12, min=0.02, max=0.5, help="bottom image fraction = floor")
    min_width_cols: int = param(4, min=1, max=200, help="narrower detections are noise")
    lockstep: bool = param(
        False, help="acknowledge each frame on sim/ack (the lockstep sim waits for it)"
    )
    pose: bool = param(True, help="visual odometry fused with state/odometry into state/pose")


def main(cfg: VisionSettings, opts: NodeOptions) -> int:
    with Node("vision", opts, params=cfg) as node:
        pub = node.publisher(keys.OBSTACLES)
        ack = node.publisher(keys.LOCKSTEP_ACK) if cfg.lockstep else None
        analyser = FrameAnalyser()
        node.add_stat("frames", lambda: analyser.frames)
        node.add_stat("bad_frames", lambda: analyser.bad_frames)
        node.add_stat("level_frames", lambda: analyser.level_frames)
        tracker = _PosePublisher(node) if cfg.pose else None

        last: list = [None, None, 0]  # the last frame's stamp, its obstacles, repeats
        node.add_stat("repeated_frames", lambda: last[2])

        def on_image(msg: CompressedImage) -> None:
            stamp = msg.timestamp.ToNanoseconds()
            if stamp == last[0]:
                # The lockstep sim sends a frame again until it is acknowledged: the same
                # answer again, not a second look (the pose would move on by a zero step).
                last[2] += 1
                _answer(last[1])
                return
            img = analyser.decode(msg)
            if img is None:
                node.log.warning(
                    "camera frame %d bytes (%s) does not decode", len(msg.data), msg.format
                )
                return
            t = msg.timestamp.ToNanoseconds() * 1e-9
            ground = tracker.poses.ground_before(t) if tracker is not None else None
            out = analyser.obstacles(msg, detect_params(node.params), img, ground)
            last[:2] = [stamp, out]
            _answer(out)
            if tracker is not None:
                # The pose waits for the frame's odometry, stamped, so it needs no lockstep.
                tracker.put(tracker.poses.frame(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), t))

        def _answer(out) -> None:
            pub.put(out)
            if ack is not None:
                # After the obstacles: the sim steps past this frame only once they are out.
                done = LockstepAck(party="vision", until=0.0)
                done.header.stamp.CopyFrom(out.header.stamp)
                ack.put(done)

        node.subscribe(keys.CAMERA_IMAGE, on_image)
        node.spin()
    return 0


class _PosePublisher:
    """The tracker and the publisher of its poses."""

    def __init__(self, node: Node):
        self.poses = PoseTracker()
        self.pub = node.publisher(keys.STATE_POSE)
        node.add_stat("pose_frames", lambda: self.poses.fusion.frames if self.poses.fusion else 0)
        node.add_stat("vo_used", lambda: self.poses.fusion.vo_used if self.poses.fusion else 0)
        node.subscribe(keys.STATE_JOINTS, self.poses.on_joints)
        node.subscribe(keys.STATE_CONTACTS, self.poses.on_contacts)
        node.subscribe(keys.GAIT_PHASE, self.poses.on_phase)
        node.subscribe(keys.STATE_ODOM, lambda m: self.put(self.poses.on_odometry(m)))

    def put(self, poses) -> None:
        for p in poses:
            self.pub.put(p)


register, run = entry("vision", VisionSettings, main)
