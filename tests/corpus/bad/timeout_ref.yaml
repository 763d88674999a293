mission: bad
root:
  timeout: {seconds: $later, do: {succeed: {}}}
