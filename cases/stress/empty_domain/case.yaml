# Stress: no fluid at all.
schema: 1
name: stress_empty_domain
description: An empty 10^3 box with every effect on; every stage must cope with zero particles
domain: {size: [0.1, 0.1, 0.1], cells: [10, 10, 10]}
fluid: []
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure, density_correction]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: always}
pressure: {tolerance: 1.0e-6, max_iterations: 500}
time: {end: 1.0, cfl: 1.0, dt_max: 0.005, output_every: 0.005, max_steps: 10}
output: {particles: false, grid: false}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.01
  energy_growth_max: 0.01
