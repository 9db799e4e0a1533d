"""The robot model: geometry, leg and body kinematics, stability, ground-plane geometry."""
