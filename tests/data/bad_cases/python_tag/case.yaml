schema: 1
name: !!python/object/apply:os.system ["echo pwned"]
domain: {size: [1, 1, 1], cells: [8, 8, 8]}
