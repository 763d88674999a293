mission: bad
root:
  succeed: {}
  fail: {}
