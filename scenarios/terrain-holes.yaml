# Holes under the feet's paths, walked in gait auto: tripod, a more stable gait at the holes.
name: terrain-holes
description: 6 cm square holes, 8 cm deep, under the left then the right feet; gait auto
terrain: {kind: holes, size: 0.06, at_x: [0.35, 0.75], at_y: [0.14, -0.14], depth: 0.08}
gait: {type: auto, step_height: 0.02}
timeline:
  - {t: 0.5, velocity: {vx: 0.06, vy: 0.0, wz: 0.0}}
duration: 20.0
