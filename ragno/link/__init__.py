"""The serial link to the robot: the frame codec and the frames <-> messages conversion."""
