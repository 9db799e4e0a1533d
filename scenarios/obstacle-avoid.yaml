# Walk a straight 2 m path with a box in the way: vision sees it, the planner walks around.
#   ragno run scenarios/obstacle-avoid.yaml --profile vision            (real time)
#   ragno run scenarios/obstacle-avoid.yaml --profile vision --lockstep (on sim time, vision
#                                           and the planner too: the same path every run)
name: obstacle-avoid
description: >-
  A straight 2 m path along x with a 0.1 x 0.3 x 0.15 m box across it at x = 1.0; the
  camera's obstacles make the planner detour around the box and rejoin the path.
terrain: {kind: flat}
start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
gait: {type: tripod, step_height: 0.03, cycle_period: 1.0}
obstacles:
  - {kind: box, x: 1.0, y: 0.0, size_x: 0.1, size_y: 0.3, height: 0.15}
path:
  - {x: 2.0, y: 0.0}
duration: 40.0
