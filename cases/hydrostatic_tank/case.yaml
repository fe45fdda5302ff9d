# A still tank must stay still.
schema: 1
name: hydrostatic_tank
description: Still water half-filling a tank; velocities must stay at solver tolerance
domain: {size: [0.2, 0.2, 0.025], cells: [16, 16, 2]}           # h = 12.5 mm
fluid:
  - box: {min: [0, 0, 0], max: [0.2, 0.1, 0.025]}
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-8, max_iterations: 1000}
time: {end: 1.0, cfl: 1.0, dt_max: 0.005, output_every: 0.05}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.01
  velocity_max: 1.0e-3
  references:
    hydrostatic_pressure: {rms_max: 1.0e-5, max_max: 1.0e-4}   # p/(rho0 g D); measured 1e-16
