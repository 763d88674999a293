mission: bad
root:
  sequence:
    - navigate
