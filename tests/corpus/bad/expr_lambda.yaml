mission: bad
root:
  check: "(lambda: 1)()"
