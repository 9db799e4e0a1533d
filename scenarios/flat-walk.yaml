# Tripod walk straight ahead on flat ground (the paper's nominal case).
name: flat-walk
description: tripod gait at 0.10 m/s on flat rigid ground
terrain: {kind: flat, friction: 1.0, softness: 0.0}
start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
gait: {type: tripod, step_height: 0.03, cycle_period: 1.0}
timeline:
  - {t: 0.0, velocity: {vx: 0.10, vy: 0.0, wz: 0.0}}
  - {t: 8.0, action: stop}
duration: 10.0
