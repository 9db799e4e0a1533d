name: walk-slantwise
description: tripod gait forward-left at 45 degrees, then back-right
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.5, velocity: {vx: 0.08, vy: 0.08}}
  - {t: 4.0, velocity: {vx: -0.08, vy: -0.08}}
duration: 7
