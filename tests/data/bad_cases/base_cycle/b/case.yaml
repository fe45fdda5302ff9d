base: ../a
name: cycle_b
