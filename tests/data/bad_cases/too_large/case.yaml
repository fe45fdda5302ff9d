schema: 1
name: too_large
domain: {size: [4, 4, 4], cells: [2048, 2048, 2048]}
fluid:
  - box: {min: [0, 0, 0], max: [4, 4, 4]}
