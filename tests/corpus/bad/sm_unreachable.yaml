mission: bad
root:
  state_machine:
    initial: a
    states:
      a: {do: {succeed: {}}, on: {success: done}}
      b: {do: {succeed: {}}, on: {success: a}}
