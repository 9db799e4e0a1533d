# Body tilt and speed up slopes of 0-20 degrees, leveling on and off, two noise seeds.
name: slopes
description: tripod up slopes of 0, 10 and 20 deg, leveling on and off, seeds 1 and 2
base: ../slope-leveling.yaml
set: {duration: 5}
grid:
  slope_deg: [0, 10, 20]
  gait.leveling: [true, false]
  seed: [1, 2]
plot: [steady_tilt_deg, steady_speed_mps, min_stability_margin_m]
