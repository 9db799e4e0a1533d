# The paper's headline: a vertical obstacle; here a 0.08 m step up across the path.
name: terrain-step-up-08
description: wave at 0.04 m/s onto a 0.08 m step whose edge is 0.45 m ahead
terrain: {kind: steps, height: 0.08, at_x: 0.45}
gait: {type: wave, climb: true}  # the climb sequence (docs/gait.md)
timeline:
  - {t: 0.0, velocity: {vx: 0.04, vy: 0.0, wz: 0.0}}
duration: 110.0
