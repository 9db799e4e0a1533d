name: walk-ripple
description: ripple gait (four feet down) straight ahead on flat ground, at its top speed
terrain: {kind: flat}
gait: {type: ripple}
timeline:
  - {t: 0.5, velocity: {vx: 0.09}}
duration: 8
