# The OpenFOAM damBreak tutorial with its obstacle: a harder case.
base: ../dam_break_2d
name: dam_break_obstacle
description: OpenFOAM damBreak tutorial with its obstacle (x = 0.292 to 0.316 m, 0.048 m high), quasi-2D
obstacles:
  - {min: [0.292, 0, 0], max: [0.316, 0.048, 0.0146]}
time: {end: 0.5, cfl: 1.0, dt_max: 0.002, output_every: 0.01}
checks:
  volume_drift_max: 0.1          # the splash over the obstacle: measured 0.041 at 0.5 s (FLIP, no density correction)
