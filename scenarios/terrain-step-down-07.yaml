# A drop across the path: the feet must find the lower ground within their reach.
name: terrain-step-down-07
description: wave at 0.04 m/s down a 0.07 m step whose edge is 0.45 m ahead
terrain: {kind: steps, height: -0.07, at_x: 0.45}
gait: {type: wave}
timeline:
  - {t: 0.0, velocity: {vx: 0.04, vy: 0.0, wz: 0.0}}
duration: 45.0
