mission: bad
root:
  check: "battery >"
