# Stress: one particle in an otherwise empty box.
schema: 1
name: stress_single_particle
description: A single particle falls through a 10^3 box and lands on the floor
domain: {size: [0.1, 0.1, 0.1], cells: [10, 10, 10]}            # h = 1 cm
fluid:
  - box: {min: [0.045, 0.055, 0.045], max: [0.055, 0.065, 0.055]}   # one lattice point
particles_per_cell: 1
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
  volume_drift_max: 0.01          # one particle's weights always sum to one cell volume
  energy_growth_max: 0.01
