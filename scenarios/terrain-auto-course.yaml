# The gait-auto course: 0.6 m of flat ground around the start, then 0.05 m rough ground.
name: terrain-auto-course
description: flat for 0.6 m, then a 0.05 m peak-to-peak heightfield; gait auto at 0.08 m/s
terrain: {kind: rough, amplitude: 0.05, seed: 3, scale: 0.08, extent: 8.0, clear_radius: 0.6,
          friction: 0.9, softness: 0.2}
gait: {type: auto, step_height: 0.02}
timeline:
  - {t: 0.5, velocity: {vx: 0.08, vy: 0.0, wz: 0.0}}
duration: 30.0
