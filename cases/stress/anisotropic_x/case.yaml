# Stress: a long, flat channel, 64 cells long and 2 high.
schema: 1
name: stress_anisotropic_x
description: A 64x2x1 channel; a full-height block of water at its left end collapses along it
domain: {size: [0.64, 0.02, 0.01], cells: [64, 2, 1]}           # h = 1 cm
fluid:
  - box: {min: [0, 0, 0], max: [0.08, 0.02, 0.01]}
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-6, max_iterations: 500}
time: {end: 1.0, cfl: 1.0, dt_max: 0.005, output_every: 0.005, max_steps: 40}
output: {particles: false, grid: false}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.05          # measured 0.002 after 40 steps (both solvers)
  energy_growth_max: 0.01
