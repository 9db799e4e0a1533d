# Rough ground, 0.03 m peak to peak (a seeded heightfield, flat around the start): wave.
name: terrain-rough-03
description: heightfield 0.03 m peak to peak, 8 cm features, wave gait at 0.03 m/s
terrain: {kind: rough, amplitude: 0.03, seed: 7, scale: 0.08, extent: 8.0, clear_radius: 0.25,
          friction: 0.9, softness: 0.2}
gait: {type: wave, step_height: 0.035, cycle_period: 3.5}
timeline:
  - {t: 0.5, velocity: {vx: 0.03, vy: 0.0, wz: 0.0}}
duration: 30.0
