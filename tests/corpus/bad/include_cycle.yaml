mission: bad
root:
  include: include_cycle_b.yaml.txt
