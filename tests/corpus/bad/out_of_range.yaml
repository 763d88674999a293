mission: bad
root:
  navigate: {goal: [1, 2], tolerance: 9}
