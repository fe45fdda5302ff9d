# The thesis's Table 3 test as literally as its text allows: 120,000 particles of 0.07 g
# in 25^3 cells of 1 cm, FLIP blend 0.05 (GridToParticles(0.05f)), forward-Euler push,
# the thesis's stages (a step runs them 3-8 then 1, 2: the same cycle). Every assumption
# is listed in README.md.
schema: 1
name: thesis_table3
description: Thesis Table 3 literally - 120,000 particles of 0.07 g packed in a 25^3 grid corner, FLIP 0.05, Euler push
domain: {size: [0.25, 0.25, 0.25], cells: [25, 25, 25]}        # h = 1 cm
fluid:
  # 50 x 48 x 50 lattice points at 2.5 mm spacing = exactly 120,000 particles, 64 per cell
  # (4.57x the 14 of rest density), in the corner on the floor.
  - box: {min: [0, 0, 0], max: [0.125, 0.12, 0.125]}
    density_ratio: 4.5714285714285714                          # 64 / 14
particles_per_cell: 14           # N_max: rest density is 14 particles per 1 cm cell
seed: 1
# rho0 = 980 kg/m^3 makes m_p = rho0 h^3 / N_max = 0.07 g exactly (thesis: "weight 0.07").
physics: {gravity: [0, -9.81, 0], density: 980, viscosity: 0}
effects: [gravity, pressure, density_correction]
transfer: {scheme: flip, flip_ratio: 0.05}                      # eq. 29 with 0.05: 95 % PIC
advection: euler                                                # PushParticles: x += dt v_p
density_correction: {mode: adaptive, alpha: 1.2, beta: 0.0, scope: global,
                     tolerance: 1.0e-4, max_iterations: 200}
pressure: {tolerance: 1.0e-5, max_iterations: 500}
# A frame is 1/60 s of simulated time, reached with CFL sub-steps (cfl 1). The report also runs
# one step per frame: --set time.cfl=10 --set time.dt_max=0.016666666666666666.
time: {end: 1.0, cfl: 1.0, dt_max: 0.016666666666666666, output_every: 0.016666666666666666}
output: {particles: false, grid: false}
solvers: [cpp, python]
checks:
  particle_count: exact
  # No volume_drift_max: the volume metric (mass / mean density) starts at the packed block's volume
  # (rho_mean 4.57) and grows ~4.6x as the block relaxes to rest density (as in dense_blob).
  density_max: 2.0
