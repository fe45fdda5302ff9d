# 2D Taylor-Green vortex in the closed box [0, pi]^2 (it satisfies free-slip walls).
schema: 1
name: taylor_green_box
description: 2D Taylor-Green vortex u = sin x cos y, v = -cos x sin y in the closed box [0, pi]^2
domain: {size: [3.141592653589793, 3.141592653589793, 0.09817477042468103], cells: [32, 32, 1]}
fluid:
  - box: {min: [0, 0, 0], max: [3.141592653589793, 3.141592653589793, 0.09817477042468103]}
particles_per_cell: 8
seed: 1
initial_velocity: {field: taylor_green, amplitude: 1.0}
physics: {gravity: [0, 0, 0], density: 1000, viscosity: 0.01}
effects: [pressure, viscosity]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-8, max_iterations: 2000}
viscosity_solver: {method: implicit, tolerance: 1.0e-8}
time: {end: 2.0, cfl: 0.5, dt_max: 0.01, output_every: 0.05}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.04         # flip measured 0.0027 over 2 s (particle clustering in the vortex)
  references:                      # E/E0 error, measured on flip (this file): see README "Validation"
    taylor_green_energy: {rms_max: 0.06, max_max: 0.1}
    jaxcfd_taylor_green_energy: {rms_max: 0.06, max_max: 0.1}
