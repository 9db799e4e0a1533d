# Stand still on flat ground: the servos hold the stance (current, drift, noise floor).
name: flat-stand
description: six legs on flat rigid ground, no motion
terrain: {kind: flat, friction: 1.0, softness: 0.0}
start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
gait: {type: tripod}
timeline:
  - {t: 0.0, action: stand}
duration: 10.0
