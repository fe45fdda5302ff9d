schema: 1
name: out_of_range
domain: {size: [1, 1, 1], cells: [8, 8, 8]}
transfer: {scheme: flip, flip_ratio: 1.5}
