mission: bad
root:
  use: nothing
