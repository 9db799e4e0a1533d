name: walk-wave
description: wave gait (five feet down, six beats a cycle) straight ahead on flat ground
terrain: {kind: flat}
gait: {type: wave}
timeline:
  - {t: 0.5, velocity: {vx: 0.035}}
duration: 10
