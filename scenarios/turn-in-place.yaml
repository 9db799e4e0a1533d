name: turn-in-place
description: tripod gait turning on the spot, counter-clockwise then clockwise
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.5, velocity: {wz: 0.6}}
  - {t: 4.0, velocity: {wz: -0.6}}
duration: 7
