base: ../b
name: cycle_a
