name: walk-start-stop
description: walk, sit down, stand up, walk again, stop and hold a stable stance
terrain: {kind: flat}
gait: {type: tripod}
timeline:
  - {t: 0.3, velocity: {vx: 0.10}}
  - {t: 2.0, action: sit}
  - {t: 4.5, action: stand}
  - {t: 6.5, action: walk}
  - {t: 8.0, action: stop}
duration: 10
