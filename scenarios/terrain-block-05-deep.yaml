# Onto and off a lower, deeper block (another case than the issue's).
name: terrain-block-05-deep
description: wave at 0.04 m/s onto and off a 0.05 m high, 0.5 m deep block from 0.45 m ahead
obstacles:
  - {kind: box, x: 0.70, y: 0.0, size_x: 0.50, size_y: 1.0, height: 0.05}
gait: {type: wave, climb: true}  # the climb sequence (docs/gait.md)
timeline:
  - {t: 0.0, velocity: {vx: 0.04, vy: 0.0, wz: 0.0}}
duration: 150.0
