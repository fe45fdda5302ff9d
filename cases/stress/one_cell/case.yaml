# Stress: every particle starts in the same cell.
schema: 1
name: stress_one_cell
description: All 64 particles in one cell (8x rest density) in a 10^3 box; they fall and spread
domain: {size: [0.1, 0.1, 0.1], cells: [10, 10, 10]}            # h = 1 cm
fluid:
  - box: {min: [0.05, 0.05, 0.05], max: [0.06, 0.06, 0.06]}     # exactly cell (5, 5, 5)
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
  volume_drift_max: 1.0           # grows as the cell spreads: measured 0.72 (gate baseline)
  energy_growth_max: 0.01
