# Uphill on a 10 degree slope that starts 0.3 m ahead, then a switch to the wave gait.
name: slope-10
description: flat, then a 10 deg slope rising along +x from x = 0.3 m
terrain: {kind: slope, angle_deg: 10, axis: x, at: 0.3, friction: 1.0, softness: 0.0}
start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
gait: {type: tripod, leveling: true}
timeline:
  - {t: 0.0, velocity: {vx: 0.10, vy: 0.0, wz: 0.0}}
  - {t: 6.0, gait: {type: wave}}
duration: 12.0
