# Holes in the feet's paths: a swing foot finds no ground (the reflex layer's case).
name: holes
description: 6 cm square holes, 8 cm deep, under the left then the right feet
terrain: {kind: holes, size: 0.06, at_x: [0.35, 0.75], at_y: [0.14, -0.14], depth: 0.08}
start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
gait: {type: tripod, step_height: 0.02}
timeline:
  - {t: 0.0, velocity: {vx: 0.06, vy: 0.0, wz: 0.0}}
duration: 15.0
