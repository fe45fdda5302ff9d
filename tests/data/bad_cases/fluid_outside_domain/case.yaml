schema: 1
name: fluid_outside_domain
domain: {size: [1, 1, 1], cells: [8, 8, 8]}
fluid:
  - box: {min: [0, 0, 0], max: [0.5, 0.5, 0.5]}
  - box: {min: [0.5, 0, 0], max: [1.5, 0.5, 0.5]}
