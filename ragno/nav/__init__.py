"""Navigation: visual odometry on the ground plane and its fusion with the leg odometry;
the occupancy map from vision's free space and A* routes on it (docs/planning.md)."""
