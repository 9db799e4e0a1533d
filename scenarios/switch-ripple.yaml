name: switch-ripple
description: tripod to ripple to wave to tripod while walking slantwise
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.3, velocity: {vx: 0.06, vy: 0.04}}
  - {t: 2.0, gait: {type: ripple}}
  - {t: 4.0, gait: {type: wave}}
  - {t: 7.0, gait: {type: tripod}}
duration: 9
