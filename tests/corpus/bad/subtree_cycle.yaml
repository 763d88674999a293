mission: bad
subtrees:
  a: {root: {use: a}}
root: {use: a}
