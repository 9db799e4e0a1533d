"""Navigation: visual odometry on the ground plane and its fusion with the leg odometry."""
