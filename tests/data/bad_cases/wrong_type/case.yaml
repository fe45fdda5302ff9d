schema: 1
name: wrong_type
domain: {size: [1, 1, 1], cells: [8, 8, 8]}
particles_per_cell: eight
