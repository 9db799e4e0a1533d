name: switch-tripod-wave
description: tripod to wave and back while walking, without stopping
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.3, velocity: {vx: 0.12}}
  - {t: 2.0, gait: {type: wave}}
  - {t: 5.0, gait: {type: tripod}}
duration: 7
