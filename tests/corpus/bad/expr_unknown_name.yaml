mission: bad
root:
  check: "fuel > 1"
