mission: bad
root:
  retry: {times: -2, do: {succeed: {}}}
