# Martin & Moyce (1952) collapse of a water column with n^2 = 2, in the tank of
# the OpenFOAM interFoam/laminar/damBreak tutorial (obstacle removed).
schema: 1
name: dam_break_2d
description: OpenFOAM damBreak tank without its obstacle, quasi-2D slab, Martin & Moyce n^2 = 2 column
domain: {size: [0.584, 0.584, 0.0146], cells: [160, 160, 4]}   # h = 3.65 mm
fluid:
  - box: {min: [0, 0, 0], max: [0.146, 0.292, 0.0146]}          # a = 0.146 m, n^2 a = 0.292 m
obstacles: []
particles_per_cell: 8
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: off}
pressure: {tolerance: 1.0e-6, max_iterations: 1000}
time: {end: 0.3, cfl: 1.0, dt_max: 0.002, output_every: 0.01}   # T = t sqrt(2g/a) reaches 3.5
measurements:
  dam: {width: 0.146, height: 0.292}
solvers: [cpp, python]
checks:
  particle_count: exact
  volume_drift_max: 0.05
  divergence_linf_max: 1.0e-3
  compare: {volume_drift: 0.02, front_x: 0.03, column_height: 0.03, fluid_cells: 2000}
  references:                    # Martin & Moyce n^2 = 2, measured: see README "Validation"
    martin_moyce_1952_front: {rms_max: 0.35, max_max: 0.5}      # Z = x/a
    martin_moyce_1952_height: {rms_max: 0.03, max_max: 0.05}    # H = h/(n^2 a)
