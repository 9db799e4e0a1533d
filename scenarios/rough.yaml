# Rough ground: a seeded heightfield, 3 cm peak to peak, flat around the start.
name: rough
description: heightfield, amplitude 0.03 m, 8 cm features, wave gait
terrain: {kind: rough, amplitude: 0.03, seed: 7, scale: 0.08, extent: 6.0, clear_radius: 0.25,
          friction: 0.9, softness: 0.2}
start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
gait: {type: wave, step_height: 0.035, cycle_period: 3.5}
timeline:
  - {t: 0.0, velocity: {vx: 0.03, vy: 0.0, wz: 0.0}}
duration: 20.0
