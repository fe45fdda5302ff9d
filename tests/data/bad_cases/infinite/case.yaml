schema: 1
name: infinite
domain: {size: [1, 1, 1], cells: [8, 8, 8]}
physics: {gravity: [0, -.inf, 0]}
