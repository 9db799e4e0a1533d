# The 0.08 m step met at 20 degrees to the path: one front foot meets it first.
name: terrain-step-up-08-angled
description: wave at 0.04 m/s onto a 0.08 m step, the path 20 degrees off its normal
terrain: {kind: steps, height: 0.08, at_x: 0.45}
start: {x: 0.0, y: 0.0, yaw_deg: 20.0}
gait: {type: wave, climb: true}  # the climb sequence (docs/gait.md)
timeline:
  - {t: 0.0, velocity: {vx: 0.04, vy: 0.0, wz: 0.0}}
duration: 110.0
