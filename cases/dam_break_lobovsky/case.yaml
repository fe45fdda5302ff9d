# Lobovsky et al. (2014), H = 0.3 m: water levels at four gauges.
schema: 1
name: dam_break_lobovsky
description: Lobovsky et al. (2014) dam break, H = 0.3 m, water levels at x = 0.300, 0.865, 1.114, 1.3625 m
domain: {size: [1.61, 0.6, 0.02], cells: [161, 60, 2]}          # h = 10 mm, quasi-2D slab
fluid:
  - box: {min: [0, 0, 0], max: [0.6, 0.3, 0.02]}
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-6, max_iterations: 1000}
time: {end: 1.2, cfl: 1.0, dt_max: 0.002, output_every: 0.01}   # T = t sqrt(g/H) reaches 6.9
measurements:
  dam: {width: 0.6, height: 0.3}
  gauges: [0.300, 0.865, 1.114, 1.3625]
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.08         # FLIP without density correction: measured 0.036 at 1.2 s
  references:                    # h/H at every gauge, measured: see README "Validation"
    lobovsky_2014_levels: {rms_max: 0.25}
