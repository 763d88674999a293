mission: bad
root:
  navigate: {}
