schema: 1
name: misspelled_key
domain: {size: [1, 1, 1], cells: [8, 8, 8]}
transfer: {schem: pic}
