# Stress: the smallest grid that still has a free surface.
schema: 1
name: stress_tiny_grid
description: A 2x2x1 grid, water in its left column collapses into the right one
domain: {size: [0.02, 0.02, 0.01], cells: [2, 2, 1]}            # h = 1 cm
fluid:
  - box: {min: [0, 0, 0], max: [0.01, 0.02, 0.01]}
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-6, max_iterations: 100}
time: {end: 1.0, cfl: 1.0, dt_max: 0.005, output_every: 0.005, max_steps: 40}
output: {particles: false, grid: false}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.1           # measured 0.085: one filled cell (the rest touch air) sets the mean density
  energy_growth_max: 0.01
