mission: bad
root:
  log: "level {battery"
