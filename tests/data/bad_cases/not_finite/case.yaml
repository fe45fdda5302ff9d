schema: 1
name: not_finite
domain: {size: [1, 1, 1], cells: [8, 8, 8]}
time:
  end: .nan
