mission: bad
root:
  parallel: {policy: most, children: [{succeed: {}}]}
