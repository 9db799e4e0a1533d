"""The live views: the Rerun view's drawing, the robot as Foxglove messages, their geometry."""
