mission: bad
root:
  check: "robot.__class__"
