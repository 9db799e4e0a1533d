# A staircase: three 0.05 m steps with 0.3 m treads.
name: terrain-stairs-05
description: wave at 0.04 m/s up three 0.05 m steps (edges at 0.45, 0.75, 1.05 m)
terrain: {kind: steps, height: 0.05, at_x: [0.45, 0.75, 1.05]}
gait: {type: wave, climb: true}  # the climb sequence (docs/gait.md)
timeline:
  - {t: 0.0, velocity: {vx: 0.04, vy: 0.0, wz: 0.0}}
duration: 240.0
