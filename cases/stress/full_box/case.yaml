# Stress: fluid touching every wall (a closed, completely filled container).
schema: 1
name: stress_full_box
description: Fluid fills the whole closed box, touching all six walls; the pure-Neumann solve must hold it still
domain: {size: [0.08, 0.08, 0.08], cells: [8, 8, 8]}            # h = 1 cm
fluid:
  - box: {min: [0, 0, 0], max: [0.08, 0.08, 0.08]}
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure, density_correction]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: adaptive, alpha: 1.05, beta: 0.0, scope: global, margin: 2,
                     tolerance: 1.0e-4, max_iterations: 200}
pressure: {tolerance: 1.0e-8, max_iterations: 1000}
time: {end: 1.0, cfl: 1.0, dt_max: 0.005, output_every: 0.005, max_steps: 40}
output: {particles: false, grid: false}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.05
  energy_growth_max: 0.01
  density_max: 2.0                # a full box has nowhere to go: it must stay near rest density
