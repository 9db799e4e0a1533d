name: demo
description: >-
  Straight ahead, sideways, a turn and back, then up a 10 degree ramp (leveled), where
  the robot switches from tripod to the wave gait without stopping.
terrain: {kind: slope, angle_deg: 10, axis: x, at: 1.0}
gait: {type: tripod, leveling: true}
timeline:
  - {t: 0.5, velocity: {vx: 0.15}}
  - {t: 3.5, velocity: {vy: 0.10}}
  - {t: 6.5, velocity: {wz: 0.52}}
  - {t: 9.5, velocity: {wz: -0.52}}
  - {t: 12.5, velocity: {vx: 0.15}}
  - {t: 18.0, gait: {type: wave}}
  - {t: 18.0, velocity: {vx: 0.035}}
duration: 24
