"""`ragno foxglove`: the robot's keys live in the Foxglove app, and its Teleop panel."""
