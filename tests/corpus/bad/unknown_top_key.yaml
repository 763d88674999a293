mission: bad
weather: rain
root: {succeed: {}}
