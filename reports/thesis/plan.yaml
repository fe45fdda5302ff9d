# The thesis report: `flipbench report thesis --out DIR` (maintainers: --out reports/thesis).
# Sizes are chosen so that the whole report runs in about 20 minutes on a quiet 2-core machine;
# what each section shortens is said here and printed in the report.
schema: 1
name: thesis
title: "The thesis experiment reproduced: Table 4 and the density-correction threshold"
notes:
  - >-
    The thesis (section 4.2) times its adaptive threshold against the correction on every frame on
    one scene (its Table 3: 120,000 particles of 0.07 g, 25x25x25 cells) and reports a 20.84 %
    shorter mean frame. This report repeats that experiment on cases/thesis_table3 (its README lists
    every assumption), asks for which thresholds alpha, beta skipping the correction pays and what
    density error it costs, and compares the local and global scope of the correction where the
    over-dense region is small.
table4:
  case: ../../cases/thesis_table3
  solver: cpp
  overrides: [time.end=0.5]          # 30 frames of 1/60 s
  modes: [off, always, adaptive]
  threads: [1, 2]
  repeats: 6
  frames:
    - name: cfl_substeps
      description: 1/60 s of simulated time per frame, reached with CFL sub-steps (cfl 1)
      overrides: []
    - name: one_step
      description: one step per frame, dt = 1/60 s unless the CFL limit at cfl 10 is smaller
      overrides: [time.cfl=10]
threshold_map:
  alpha: [1.0, 1.02, 1.05, 1.1, 1.2, 1.5, 2.0]
  beta: [0, 0.25, 0.5, 1.0]
  settle_time: 0.2
  density_limit: 1.1
  thesis_point: [1.2, 0.0]             # the thesis gives no alpha, beta: the case library's default
  cases:
    - case: ../../cases/thesis_table3
      label: thesis_table3
      overrides: [domain.refine=0.6, time.end=0.5]
      variant: "15^3 cells (refine 0.6, ~26k particles), t <= 0.5 s, CFL sub-steps, 1 thread"
      repeats: 3
      threads: 1
      check_full_resolution: true    # one always run at 25^3 (~5 s): is the coarsened grid the cause?
    - case: ../../cases/dam_break_2d
      label: dam_break_2d
      overrides: ["effects=[gravity, pressure, density_correction]", domain.refine=0.5]
      variant: "80x80x2 cells (half resolution), t <= 0.3 s, 1 thread"
      repeats: 3
      threads: 1
small_blob:
  case: ../../cases/small_blob
  solver: cpp
  repeats: 10                          # ~2 s each; the stage ratio is noisy on a loaded machine
  threads: 1
