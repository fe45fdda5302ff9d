schema: 1
name: syntax_error
domain: {size: [1, 1, 1], cells: [8, 8, 8]
fluid: []
