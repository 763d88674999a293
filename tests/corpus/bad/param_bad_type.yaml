mission: bad
params:
  n: {type: widget}
root: {succeed: {}}
