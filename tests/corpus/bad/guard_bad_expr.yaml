mission: bad
guards:
  - {when: "battery <", do: {succeed: {}}}
root: {succeed: {}}
