schema: 1
name: zero_cells
domain:
  size: [1, 1, 1]
  cells: [8, 0, 8]
