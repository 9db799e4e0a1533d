# A 0.05 m step in the ripple gait (four feet down, faster than wave).
name: terrain-step-up-05-ripple
description: ripple at 0.06 m/s onto a 0.05 m step whose edge is 0.45 m ahead
terrain: {kind: steps, height: 0.05, at_x: 0.45}
gait: {type: ripple, climb: true}  # the climb sequence (docs/gait.md)
timeline:
  - {t: 0.0, velocity: {vx: 0.06, vy: 0.0, wz: 0.0}}
duration: 110.0
