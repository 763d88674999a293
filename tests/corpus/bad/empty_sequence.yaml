mission: bad
root:
  sequence: []
