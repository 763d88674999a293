mission: bad
root:
  for_each: {items: [1], as: 3, do: {succeed: {}}}
