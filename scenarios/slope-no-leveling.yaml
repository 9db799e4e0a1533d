name: slope-no-leveling
description: the same 10 degree climb with leveling off (the body follows the ground)
terrain: {kind: slope, angle_deg: 10, axis: x}
gait: {type: tripod, leveling: false}
timeline:
  - {t: 0.5, velocity: {vx: 0.10}}
duration: 8
