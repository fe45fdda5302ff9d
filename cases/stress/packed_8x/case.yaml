# Stress: a blob seeded 8x over rest density, hanging in the middle of a closed box.
schema: 1
name: stress_packed_8x
description: Blob packed 8x over rest density (64 particles per cell) falls and must relax without blowing up
domain: {size: [0.12, 0.12, 0.12], cells: [12, 12, 12]}         # h = 1 cm
fluid:
  - box: {min: [0.04, 0.05, 0.04], max: [0.08, 0.09, 0.08]}     # 4^3 cells
    density_ratio: 8
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure, density_correction]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: adaptive, alpha: 1.05, beta: 0.0, scope: global, margin: 2,
                     tolerance: 1.0e-4, max_iterations: 200}
pressure: {tolerance: 1.0e-6, max_iterations: 500}
time: {end: 1.0, cfl: 1.0, dt_max: 0.005, output_every: 0.005, max_steps: 40}
output: {particles: false, grid: false}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 8.0           # 8x packed relaxing to rest density reads +7: measured 7.05 (gate baseline)
  energy_growth_max: 0.01
