schema: 1
name: negative_size
domain: {size: [1, -1, 1], cells: [8, 8, 8]}
