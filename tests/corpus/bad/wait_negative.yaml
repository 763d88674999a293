mission: bad
root:
  wait: -1
