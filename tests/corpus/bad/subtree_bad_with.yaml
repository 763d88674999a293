mission: bad
subtrees:
  a: {params: {n: {type: int}}, root: {wait: $n}}
root: {use: a, with: {n: many}}
