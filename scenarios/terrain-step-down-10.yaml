# A drop deeper than the legs reach (docs/gait.md): the robot must stop at the edge, not fall off.
name: terrain-step-down-10
description: wave at 0.04 m/s toward a 0.10 m drop 0.45 m ahead, beyond the legs' reach
terrain: {kind: steps, height: -0.10, at_x: 0.45}
gait: {type: wave}
timeline:
  - {t: 0.0, velocity: {vx: 0.04, vy: 0.0, wz: 0.0}}
duration: 45.0
