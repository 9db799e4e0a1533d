name: slope-leveling
description: tripod gait up a 10 degree slope, body leveled on the inclinometer
terrain: {kind: slope, angle_deg: 10, axis: x}
gait: {type: tripod, leveling: true}
timeline:
  - {t: 0.5, velocity: {vx: 0.10}}
duration: 8
