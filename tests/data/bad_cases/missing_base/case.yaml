base: ../no_such_case
name: missing_base
