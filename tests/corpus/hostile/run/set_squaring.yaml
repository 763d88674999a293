# a whole number squared on every repeat: 2**12 times the digits (seconds per product)
mission: set_squaring
root:
  sequence:
    - set: {n: 123456789012345678901234567890}
    - repeat: {times: 12, do: {set: {n: {expr: "n * n"}}}}
