# Down a 10 degree slope that starts 0.3 m ahead, leveled, tripod.
name: terrain-slope-down
description: flat, then a 10 deg slope falling along +x from x = 0.3 m; tripod, leveling
terrain: {kind: slope, angle_deg: -10, axis: x, at: 0.3, friction: 1.0}
gait: {type: tripod, leveling: true}
timeline:
  - {t: 0.5, velocity: {vx: 0.08, vy: 0.0, wz: 0.0}}
duration: 15.0
