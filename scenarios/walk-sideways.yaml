name: walk-sideways
description: tripod gait to the left (crab walk) on flat ground
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.5, velocity: {vy: 0.10}}
duration: 6
