name: walk-backward
description: tripod gait backwards on flat ground
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.5, velocity: {vx: -0.12}}
duration: 6
