mission: bad
root: {succeed: {}}
---
mission: again
