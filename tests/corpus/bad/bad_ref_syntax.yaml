mission: bad
root:
  navigate: {goal: $1abc}
