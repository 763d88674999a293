mission: bad
root:
  check: "__import__('os')"
