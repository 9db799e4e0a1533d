"""The recorder's derived channels (/tf, /body_pose, /scene), from ragno.view.foxglove_scene."""

from ragno.view.foxglove_scene import INPUTS, TOPICS, Deriver

__all__ = ["INPUTS", "TOPICS", "Deriver"]
