mission: bad
root:
  sequence:
    - fly_to: {goal: [1, 2]}
