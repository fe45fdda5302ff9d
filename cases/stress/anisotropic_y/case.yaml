# Stress: a tall tube one cell wide, 64 cells high.
schema: 1
name: stress_anisotropic_y
description: A 1x64x1 tube; a 16-cell water column released below the lid falls 0.40 m and lands on the floor
domain: {size: [0.01, 0.64, 0.01], cells: [1, 64, 1]}           # h = 1 cm
fluid:
  - box: {min: [0, 0.40, 0], max: [0.01, 0.56, 0.01]}             # 8 cells below the lid
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-6, max_iterations: 500}
time: {end: 1.0, cfl: 1.0, dt_max: 0.005, output_every: 0.005, max_steps: 100}   # lands near step 73
output: {particles: false, grid: false}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.05          # measured 0.006 (both solvers)
  energy_growth_max: 0.01
