schema: 1
name: dam_break_2d
description: OpenFOAM damBreak tank without the obstacle, quasi-2D slab; Martin & Moyce n^2 = 2 column
domain: {size: [0.584, 0.584, 0.0146], cells: [80, 80, 2]}
fluid:
  - box: {min: [0, 0, 0], max: [0.146, 0.292, 0.0146]}
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-6, max_iterations: 1000}
time: {end: 0.4, cfl: 1.0, dt_max: 0.002, output_every: 0.01}
measurements:
  dam: {width: 0.146, height: 0.292}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.05
