schema: 1
name: missing_key
fluid: []
