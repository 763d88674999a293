mission: bad
mission: again
root: {succeed: {}}
