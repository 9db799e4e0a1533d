"""The vision service (layer 2): camera/image -> vision/obstacles (distance, bearing, free way).

Each frame is analysed as it comes (`frames.py`; the detection itself is `detect.py`).
"""

from __future__ import annotations

from dataclasses import dataclass

from ragno.services.vision.frames import FrameAnalyser, detect_params

from ragno.config import Settings, param
from ragno.msgs import CompressedImage, LockstepAck, keys
from ragno.runtime.node import Node, NodeOptions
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


def main(cfg: VisionSettings, opts: NodeOptions) -> int:
    with Node("vision", opts, params=cfg) as node:
        pub = node.publisher(keys.OBSTACLES)
        ack = node.publisher(keys.LOCKSTEP_ACK) if cfg.lockstep else None
        analyser = FrameAnalyser()
        node.add_stat("frames", lambda: analyser.frames)
        node.add_stat("bad_frames", lambda: analyser.bad_frames)

        def on_image(msg: CompressedImage) -> None:
            out = analyser.obstacles(msg, detect_params(node.params))
            if out is None:
                node.log.warning(
                    "camera frame %d bytes (%s) does not decode", len(msg.data), msg.format
                )
                return
            pub.put(out)
            if ack is not None:
                # After the obstacles: the sim steps past this frame only once they are out.
                done = LockstepAck(party="vision", until=0.0)
                done.header.stamp.CopyFrom(out.header.stamp)
                ack.put(done)

        node.subscribe(keys.CAMERA_IMAGE, on_image)
        node.spin()
    return 0


register, run = entry("vision", VisionSettings, main)
