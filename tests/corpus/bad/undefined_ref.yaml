mission: bad
root:
  navigate: {goal: $nowhere}
