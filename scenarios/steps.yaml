# Two 3 cm steps up (the paper's robot climbed obstacles up to 8 cm).
name: steps
description: steps of 0.03 m at x = 0.4 and 0.7 m, wave gait
terrain: {kind: steps, height: 0.03, at_x: [0.4, 0.7], friction: 1.0}
start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
gait: {type: wave, step_height: 0.04, cycle_period: 4.0}
timeline:
  - {t: 0.0, velocity: {vx: 0.03, vy: 0.0, wz: 0.0}}
duration: 30.0
