mission: bad
root:
  state_machine:
    initial: a
    states:
      a: {on: {success: done}}
