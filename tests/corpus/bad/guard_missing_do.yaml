mission: bad
guards:
  - {when: "battery < 0.2"}
root: {succeed: {}}
