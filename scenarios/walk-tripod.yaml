name: walk-tripod
description: tripod gait straight ahead on flat ground at the paper's 0.16 m/s
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.5, velocity: {vx: 0.16}}
duration: 8
