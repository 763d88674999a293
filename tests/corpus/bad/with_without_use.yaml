mission: bad
root: {succeed: {}, with: {a: 1}}
