# The thesis's test (its Table 3): 120,000 particles of 0.07 g in 25^3 cells,
# packed into one corner so that cells start ~4.4x above rest density.
schema: 1
name: dense_blob
description: Thesis Table 3 scene, ~120k particles packed 4.4x over rest density in a 25^3 grid corner
domain: {size: [0.25, 0.25, 0.25], cells: [25, 25, 25]}        # h = 1 cm
fluid:
  - box: {min: [0, 0, 0], max: [0.125, 0.125, 0.125]}          # one eighth of the box
    density_ratio: 4.39                                         # 14 * 4.39 * 12.5^3 ~ 120k particles
particles_per_cell: 14           # water at 1 g/cm^3 in 1 cm cells: m_p = 0.0714 g (thesis: 0.07 g)
seed: 1
physics: {gravity: [0, -9.81, 0], density: 1000, viscosity: 0}
effects: [gravity, pressure, density_correction]
transfer: {scheme: flip, flip_ratio: 0.95}
advection: rk2
density_correction: {mode: adaptive, alpha: 1.2, beta: 0.0, scope: global, margin: 2,
                     tolerance: 1.0e-4, max_iterations: 200}
pressure: {tolerance: 1.0e-5, max_iterations: 500}
time: {end: 2.0, cfl: 1.0, dt_max: 0.005, output_every: 0.05}
solvers: [cpp, python]
checks:
  particle_count: exact
  # No volume_drift_max: V = mass / mean density starts at the blob's packed volume (rho_mean 4.39:
  # 49 x 49 x 50 = 120,050 particles for 120,039) and is meant to grow ~4.4x as the blob relaxes
  # to rest density, so its drift measures nothing here.
  density_max: 2.0
