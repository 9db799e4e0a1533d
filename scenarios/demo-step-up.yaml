# The demo's second part: the paper's headline obstacle, climbed by the sensed sequence.
name: demo-step-up
description: >-
  Wave at 0.04 m/s toward a 0.05 m step 0.25 m ahead: the front leg finds the edge, the
  climb sequence crosses it leg by leg, and the robot walks on along the top.
terrain: {kind: steps, height: 0.05, at_x: 0.25}
gait: {type: wave, climb: true}  # the climb sequence (docs/gait.md, "Climbing")
timeline:
  - {t: 0.0, velocity: {vx: 0.04, vy: 0.0, wz: 0.0}}
duration: 90.0
