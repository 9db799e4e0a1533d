# Onto and off a block: 0.08 m high, 0.3 m deep, wider than the robot.
name: terrain-block-08
description: wave at 0.04 m/s onto and off a 0.08 m high, 0.3 m deep block from 0.45 m ahead
obstacles:
  - {kind: box, x: 0.60, y: 0.0, size_x: 0.30, size_y: 1.0, height: 0.08}
gait: {type: wave, climb: true}  # the climb sequence (docs/gait.md)
timeline:
  - {t: 0.0, velocity: {vx: 0.04, vy: 0.0, wz: 0.0}}
duration: 150.0
