mission: bad
root:
  include: no_such_file.yaml
