# Speed and stability margin of the three gaits over friction x softness (docs/sweeps.md).
name: gaits-ground
description: tripod, ripple and wave walking flat ground of 3 frictions x 3 softnesses
base: ../walk-tripod.yaml
set: {duration: 5, speed: 0.16}
grid:
  gait: [tripod, ripple, wave]
  friction: [0.2, 0.6, 1.0]
  softness: [0.0, 0.4, 0.8]
plot: [steady_speed_mps, min_stability_margin_m, max_tilt_deg]
