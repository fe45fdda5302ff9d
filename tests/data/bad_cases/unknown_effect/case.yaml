schema: 1
name: unknown_effect
domain: {size: [1, 1, 1], cells: [8, 8, 8]}
effects: [gravity, presure]
