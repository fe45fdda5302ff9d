# Stress: a fast slab of water shot at a solid wall (an obstacle), then at the domain wall.
schema: 1
name: stress_jet_into_wall
description: Slab of water at 5 m/s (one cell per step) hits a solid wall, splashes over it onto the far wall
domain: {size: [0.32, 0.08, 0.01], cells: [64, 16, 2]}          # h = 5 mm, quasi-2D
fluid:
  - box: {min: [0.02, 0.02, 0], max: [0.10, 0.06, 0.01]}
    velocity: [5, 0, 0]
obstacles:
  - {min: [0.22, 0, 0], max: [0.24, 0.05, 0.01]}               # a wall 4 cells wide, 10 of 16 high
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-6, max_iterations: 1000}
time: {end: 1.0, cfl: 1.0, dt_max: 0.005, output_every: 0.002, max_steps: 80}   # reaches the solid wall at step ~24
output: {particles: false, grid: false}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.1           # measured 0.040 (both solvers)
  energy_growth_max: 0.01
