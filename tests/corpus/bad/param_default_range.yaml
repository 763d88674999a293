mission: bad
params:
  r: {type: float, default: 0.1, min: 0.3}
root: {succeed: {}}
