mission: bad
root:
  sequence: [
