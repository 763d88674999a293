mission: bad
root: !!python/object:os.system {succeed: {}}
