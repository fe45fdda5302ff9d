# A 3D water column for scaling: --set domain.refine=3.2 gives ~1M particles.
schema: 1
name: dam_break_3d
description: 3D dam break for scaling; domain.refine = 1 gives ~31k particles, 3.2 gives ~1M
domain: {size: [1.0, 0.5, 0.5], cells: [40, 20, 20], refine: 1.0}
fluid:
  - box: {min: [0, 0, 0], max: [0.4, 0.3, 0.5]}
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-5, max_iterations: 500}
time: {end: 1.0, cfl: 1.0, dt_max: 0.005, output_every: 0.02}
measurements:
  dam: {width: 0.4, height: 0.3}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.05
