mission: bad
root:
  succeed: {}
  on_failure: {then: pray}
