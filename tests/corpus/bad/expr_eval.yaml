mission: bad
root:
  check: "eval('1')"
