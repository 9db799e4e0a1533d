name: turn-walking
description: tripod gait walking a left-hand arc (forward and turning at once)
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.5, velocity: {vx: 0.10, wz: 0.4}}
duration: 8
