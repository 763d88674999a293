mission: bad
teleop_override: maybe
root: {succeed: {}}
