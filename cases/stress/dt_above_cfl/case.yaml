# Stress: dt_max and the output interval 200x above the CFL step; the CFL limit must bind.
schema: 1
name: stress_dt_above_cfl
description: dt_max = 1 s while the CFL step is ~5 ms; the solver must take the CFL step, never dt_max
domain: {size: [0.2, 0.1, 0.02], cells: [20, 10, 2]}            # h = 1 cm
fluid:
  - box: {min: [0, 0, 0], max: [0.1, 0.05, 0.02]}
    velocity: [2, 0, 0]                                         # CFL step h / 2 m/s = 5 ms at t = 0
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-6, max_iterations: 1000}
time: {end: 100.0, cfl: 1.0, dt_max: 1.0, output_every: 1.0, max_steps: 40}
output: {particles: false, grid: false}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.1           # measured 0.061: the block tears open on the wall (rho_mean 0.94)
  energy_growth_max: 0.01
