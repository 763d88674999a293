mission: bad
root:
  state_machine:
    initial: z
    states:
      a: {do: {succeed: {}}}
