mission: bad
root:
  state_machine:
    states:
      a: {do: {succeed: {}}}
