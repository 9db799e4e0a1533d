# Issue 13's case: a two-waypoint path past two boxes, one of them turned 30 degrees, tripod.
#   ragno run scenarios/two-boxes.yaml --profile vision --lockstep   (repeatable)
#   ragno run scenarios/two-boxes.yaml --profile vision              (real time)
# The planner maps what the camera sees and searches the map for a way (docs/planning.md).
name: two-boxes
description: >-
  Waypoints (1.6, 0) then (3.0, 0.9); a 0.1 x 0.4 m box turned 30 degrees across the first
  leg at x = 0.8 and a 0.3 x 0.2 m box beside the second at (2.3, 0.45). The robot must
  pass both with clearance and reach the second waypoint.
terrain: {kind: flat}
start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
gait: {type: tripod, step_height: 0.03, cycle_period: 1.0}
obstacles:
  - {kind: box, x: 0.8, y: 0.05, size_x: 0.1, size_y: 0.4, height: 0.15, yaw_deg: 30}
  - {kind: box, x: 2.3, y: 0.45, size_x: 0.3, size_y: 0.2, height: 0.12}
path:
  - {x: 1.6, y: 0.0}
  - {x: 3.0, y: 0.9}
duration: 70.0
