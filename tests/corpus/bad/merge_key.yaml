base: &b {x: 1}
mission: bad
root:
  <<: *b
