root: {succeed: {}}
